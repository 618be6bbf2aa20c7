//! Reading and writing safetensors files with string metadata, mapping every
//! failure (missing, truncated, corrupt) to [`AgentError::File`].

use std::collections::HashMap;
use std::io::Read;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::{AgentError, Result};
use crate::staged_file::StagedFile;

/// A tensor to write: name, dims and little-endian bytes.
#[derive(Debug)]
pub struct Entry {
    name: String,
    dtype: Dtype,
    dims: Vec<usize>,
    bytes: Vec<u8>,
}

impl Entry {
    /// An f32 tensor.
    pub fn f32(name: &str, dims: Vec<usize>, v: &[f32]) -> Self {
        let bytes = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        Self {
            name: name.into(),
            dtype: Dtype::F32,
            dims,
            bytes,
        }
    }

    /// An f64 tensor.
    pub fn f64(name: &str, dims: Vec<usize>, v: &[f64]) -> Self {
        let bytes = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        Self {
            name: name.into(),
            dtype: Dtype::F64,
            dims,
            bytes,
        }
    }

    /// A u8 tensor.
    pub fn u8(name: &str, dims: Vec<usize>, v: &[u8]) -> Self {
        Self {
            name: name.into(),
            dtype: Dtype::U8,
            dims,
            bytes: v.to_vec(),
        }
    }
}

/// A tensor read back: dtype, dims and raw little-endian bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct RawTensor {
    /// Element type.
    pub dtype: Dtype,
    /// Shape.
    pub dims: Vec<usize>,
    /// Raw data.
    pub bytes: Vec<u8>,
}

impl RawTensor {
    /// The data as f32, or an error naming the actual dtype.
    pub fn to_f32(&self) -> std::result::Result<Vec<f32>, String> {
        match self.dtype {
            Dtype::F32 => Ok(self
                .bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()),
            d => Err(format!("tensor is {d:?}, expected F32")),
        }
    }

    /// The data as f64, or an error naming the actual dtype.
    pub fn to_f64(&self) -> std::result::Result<Vec<f64>, String> {
        match self.dtype {
            Dtype::F64 => Ok(self
                .bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("chunk of 8")))
                .collect()),
            d => Err(format!("tensor is {d:?}, expected F64")),
        }
    }

    /// The data as u8, or an error naming the actual dtype.
    pub fn into_u8(self) -> std::result::Result<Vec<u8>, String> {
        match self.dtype {
            Dtype::U8 => Ok(self.bytes),
            d => Err(format!("tensor is {d:?}, expected U8")),
        }
    }
}

/// Writes `entries` and `meta` to `path` (via a temporary file and rename:
/// a failed write, a full disk included, is an error naming the cause and
/// leaves the previous file as it was; [`crate::staged_file`]).
pub fn write_file(path: &Path, entries: &[Entry], meta: HashMap<String, String>) -> Result<()> {
    stage_file(path, entries, meta)?.commit()
}

/// [`write_file`] up to the rename: the caller commits it, e.g. after the
/// other files of a checkpoint are staged too.
pub fn stage_file(
    path: &Path,
    entries: &[Entry],
    meta: HashMap<String, String>,
) -> Result<StagedFile> {
    let views = entries
        .iter()
        .map(|e| {
            TensorView::new(e.dtype, e.dims.clone(), &e.bytes)
                .map(|v| (e.name.clone(), v))
                .map_err(|err| AgentError::file(path, format!("tensor `{}`: {err}", e.name)))
        })
        .collect::<Result<Vec<_>>>()?;
    let bytes = safetensors::serialize(views, Some(meta))
        .map_err(|e| AgentError::file(path, format!("cannot serialise: {e}")))?;
    StagedFile::bytes(path, &bytes)
}

/// Largest safetensors file [`read_file`] accepts (1 GiB; a thesis decoder
/// is about 30 MB, a cached dataset of 10,000 frames about 200 MB).
pub const MAX_SAFETENSORS_BYTES: u64 = 1 << 30;

/// Largest JSON file (checkpoint metadata, bank index) the loaders accept.
pub const MAX_JSON_BYTES: u64 = 1 << 20;

/// Reads a whole file of at most `limit` bytes: a larger (or endless) file is
/// an [`AgentError::File`] before anything is allocated for it.
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>> {
    let file = std::fs::File::open(path)
        .map_err(|e| AgentError::file(path, format!("cannot read: {e}")))?;
    // The stated size first (a huge file fails without being read), then at
    // most one byte past the limit (files without a size, e.g. pipes).
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    if len > limit {
        return Err(AgentError::file(
            path,
            format!("file of {len} bytes exceeds the limit of {limit} bytes"),
        ));
    }
    let mut bytes = Vec::new();
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| AgentError::file(path, format!("cannot read: {e}")))?;
    if bytes.len() as u64 > limit {
        return Err(AgentError::file(
            path,
            format!("file exceeds the limit of {limit} bytes"),
        ));
    }
    Ok(bytes)
}

/// Reads a UTF-8 text file of at most [`MAX_JSON_BYTES`].
pub fn read_json_text(path: &Path) -> Result<String> {
    String::from_utf8(read_bounded(path, MAX_JSON_BYTES)?).map_err(|e| {
        AgentError::file(
            path,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// Reads every tensor and the metadata of a safetensors file (at most
/// [`MAX_SAFETENSORS_BYTES`]).
pub fn read_file(path: &Path) -> Result<(HashMap<String, RawTensor>, HashMap<String, String>)> {
    let bytes = read_bounded(path, MAX_SAFETENSORS_BYTES)?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| {
        AgentError::file(
            path,
            format!("not a valid safetensors file (truncated or corrupt?): {e}"),
        )
    })?;
    let (_, md) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| AgentError::file(path, format!("bad safetensors header: {e}")))?;
    let meta = md.metadata().clone().unwrap_or_default();
    let mut out = HashMap::new();
    for (name, view) in st.tensors() {
        out.insert(
            name,
            RawTensor {
                dtype: view.dtype(),
                dims: view.shape().to_vec(),
                bytes: view.data().to_vec(),
            },
        );
    }
    Ok((out, meta))
}
