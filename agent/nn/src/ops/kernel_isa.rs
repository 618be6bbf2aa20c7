//! Which vector extensions the hand-written kernels may use: what the CPU
//! has, or less where the environment variable `AIFNAV_KERNELS` asks for
//! it (`auto`, the default; `amx`, `avx512`, `avx2` or `generic`), to
//! compare the copies side by side or to run the generic code on a machine
//! that has more (`avx512` on an AMX CPU keeps the Jacobian on the f32
//! kernels). A request for an extension the CPU lacks is an error
//! ([`requested`]) that the CLI and the Python module report before any
//! kernel runs; the kernels themselves never go beyond the CPU
//! ([`allowed`]), so it can never become an illegal instruction.
//! [`force`] sets the same choice from code (tests comparing the copies,
//! benchmarks). Outside this switch: the `gemm` crate's own run-time choice
//! (its GEMMs are the same under every setting) and the renderer's copies
//! (the env crate's, bit-identical to each other and tested per copy).

use std::sync::atomic::{AtomicU8, Ordering};

use crate::error::{AgentError, Result};

/// The environment variable read (once per process).
pub const KERNELS_ENV: &str = "AIFNAV_KERNELS";

/// The kernel copies, from the least to the most demanding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum KernelIsa {
    /// Plain Rust (what the compiler makes of it for the baseline target).
    Generic,
    /// AVX2 and FMA.
    Avx2,
    /// AVX-512F/BW (and AVX2 and FMA).
    Avx512,
    /// AVX-512 plus AMX bf16 tiles, with the process' permission to use
    /// them ([`super::amx::available`]): the Jacobian's AMX pass under
    /// `JacobianPrecision::Auto`.
    Amx,
}

impl KernelIsa {
    /// The most demanding copy this CPU can run.
    pub fn detected() -> KernelIsa {
        #[cfg(target_arch = "x86_64")]
        {
            let avx2 =
                std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
            if avx2
                && std::is_x86_feature_detected!("avx512f")
                && std::is_x86_feature_detected!("avx512bw")
            {
                return if super::amx::available() {
                    KernelIsa::Amx
                } else {
                    KernelIsa::Avx512
                };
            }
            if avx2 {
                return KernelIsa::Avx2;
            }
        }
        KernelIsa::Generic
    }

    /// The name `AIFNAV_KERNELS` takes.
    pub fn name(self) -> &'static str {
        match self {
            KernelIsa::Generic => "generic",
            KernelIsa::Avx2 => "avx2",
            KernelIsa::Avx512 => "avx512",
            KernelIsa::Amx => "amx",
        }
    }

    /// Every copy, from the least demanding.
    pub const ALL: [KernelIsa; 4] = [
        KernelIsa::Generic,
        KernelIsa::Avx2,
        KernelIsa::Avx512,
        KernelIsa::Amx,
    ];

    fn code(self) -> u8 {
        self as u8 + 1
    }

    fn from_code(c: u8) -> Option<KernelIsa> {
        Self::ALL.get(usize::from(c).checked_sub(1)?).copied()
    }
}

impl std::fmt::Display for KernelIsa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Parses a value of `AIFNAV_KERNELS` against the CPU's `detected` copy:
/// `None` for `auto` (or empty), the copy asked for if the CPU has it.
pub fn parse(value: &str, detected: KernelIsa) -> Result<Option<KernelIsa>> {
    let want = match value.trim().to_ascii_lowercase().as_str() {
        "" | "auto" => return Ok(None),
        "generic" => KernelIsa::Generic,
        "avx2" => KernelIsa::Avx2,
        "avx512" => KernelIsa::Avx512,
        "amx" => KernelIsa::Amx,
        other => {
            return Err(AgentError::Invalid(format!(
                "{KERNELS_ENV}={other}: expected auto, amx, avx512, avx2 or generic"
            )));
        }
    };
    check(want, detected)?;
    Ok(Some(want))
}

/// `want` if a CPU whose best copy is `detected` can run it.
fn check(want: KernelIsa, detected: KernelIsa) -> Result<KernelIsa> {
    if want > detected {
        return Err(AgentError::Invalid(format!(
            "{KERNELS_ENV}={want}: this CPU has no {want} (its best kernels: {detected}); \
             unset it or ask for {detected} or less"
        )));
    }
    Ok(want)
}

/// The copy `AIFNAV_KERNELS` asks for (`None`: auto), or why it cannot be had.
pub fn requested() -> Result<Option<KernelIsa>> {
    match std::env::var(KERNELS_ENV) {
        Ok(v) => parse(&v, KernelIsa::detected()),
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(_)) => Err(AgentError::Invalid(format!(
            "{KERNELS_ENV} is not valid UTF-8"
        ))),
    }
}

/// The choice in force: 0 until first read, else [`KernelIsa::code`].
static ALLOWED: AtomicU8 = AtomicU8::new(0);

/// The most demanding copy the kernels may use: the CPU's, lowered to what
/// `AIFNAV_KERNELS` asks for when that is valid (an invalid request leaves
/// the CPU's choice; [`requested`] reports it), or what [`force`] set.
pub fn allowed() -> KernelIsa {
    if let Some(isa) = KernelIsa::from_code(ALLOWED.load(Ordering::Relaxed)) {
        return isa;
    }
    let detected = KernelIsa::detected();
    let isa = requested().ok().flatten().unwrap_or(detected).min(detected);
    // A concurrent first read computes the same value.
    ALLOWED.store(isa.code(), Ordering::Relaxed);
    isa
}

/// Makes the kernels use `isa` (and nothing beyond it) from now on, for
/// the whole process; a copy this CPU cannot run is an error and changes
/// nothing. Kernels already running finish on the copy they started with.
pub fn force(isa: KernelIsa) -> Result<()> {
    check(isa, KernelIsa::detected())?;
    ALLOWED.store(isa.code(), Ordering::Relaxed);
    Ok(())
}

/// The copies this CPU can run, from the least demanding.
pub fn available() -> Vec<KernelIsa> {
    let detected = KernelIsa::detected();
    KernelIsa::ALL
        .into_iter()
        .filter(|&i| i <= detected)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_beyond_the_cpu_is_an_error_not_a_lower_copy() {
        let e = parse("avx512", KernelIsa::Avx2).unwrap_err().to_string();
        assert!(e.contains("this CPU has no avx512"), "{e}");
        assert!(parse("AVX2", KernelIsa::Generic).is_err());
        let e = parse("amx", KernelIsa::Avx512).unwrap_err().to_string();
        assert!(e.contains("this CPU has no amx"), "{e}");
        let e = parse("sse9", KernelIsa::Amx).unwrap_err().to_string();
        assert!(e.contains("expected auto, amx"), "{e}");
    }

    #[test]
    fn requests_within_the_cpu_are_taken() {
        assert_eq!(parse("auto", KernelIsa::Avx2).unwrap(), None);
        assert_eq!(parse("", KernelIsa::Generic).unwrap(), None);
        assert_eq!(
            parse("generic", KernelIsa::Avx512).unwrap(),
            Some(KernelIsa::Generic)
        );
        assert_eq!(
            parse(" avx2 ", KernelIsa::Avx512).unwrap(),
            Some(KernelIsa::Avx2)
        );
        assert_eq!(
            parse("avx512", KernelIsa::Avx512).unwrap(),
            Some(KernelIsa::Avx512)
        );
        assert_eq!(parse("amx", KernelIsa::Amx).unwrap(), Some(KernelIsa::Amx));
        assert!(allowed() <= KernelIsa::detected());
        assert_eq!(available().last(), Some(&KernelIsa::detected()));
        for c in KernelIsa::ALL {
            assert_eq!(KernelIsa::from_code(c.code()), Some(c));
        }
    }
}
