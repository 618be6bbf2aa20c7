//! Datasets of (normalised pose, image) pairs sampled from a world: uniform
//! random poses in the world's area (rejecting poses where the robot would
//! collide), rendered there. In a world whose resets sample the heading
//! (`reset_heading = "uniform"`, [`World::pose_dim`] 3) every sample draws
//! its heading uniformly on `[-pi, pi)` too, after its position (so
//! fixed-heading worlds keep their random stream), and its decoder input is
//! the encoding `(u, v, cos h, sin h)` ([`aifnav_nn::pose_input`]). Seeded and reproducible; rendering is parallel
//! (each worker owns an [`Env`] and renders through [`Env::render_at`]); an
//! optional safetensors cache skips re-rendering.
//!
//! Images are stored as CHW `u8` (what the camera produces) and converted to
//! `[0, 1]` floats per batch: a thesis-size dataset is 192 MB instead of 768.

use std::collections::HashMap;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use aifnav_env::world::Shape;
use aifnav_env::{Area, Env, EnvBuilder, Frame, HeadingSampling, Pose, RenderQuality, World};
use aifnav_nn::checkpoint::WorldInfo;
use aifnav_nn::pose_input::{self, POSITION_ONLY, WITH_HEADING};
use aifnav_nn::safetensors_io::{Entry, read_file, write_file};
use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{AgentError, Result};

/// Image shape of every dataset `[C, H, W]`.
pub const IMAGE_SHAPE: [usize; 3] = [3, 80, 80];
const IMAGE_LEN: usize = 3 * 80 * 80;

/// Format version of the cache files (bump when their meaning changes).
const CACHE_VERSION: &str = "1";

/// Samples of one world.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// World name.
    pub world: String,
    /// Class index of the world (for the classifier).
    pub class: usize,
    /// Coordinates of a pose: 2 `(x, y)`, or 3 with the heading.
    pub pose_dim: usize,
    /// Metric positions `(x, y)` of the samples.
    pub poses_m: Vec<[f64; 2]>,
    /// The headings of the samples in radians on `[-pi, pi)` (pose_dim 3;
    /// empty for 2, where every sample has the world's `start_yaw`).
    pub headings: Vec<f64>,
    /// The decoder inputs of the samples (`n * input_width`): the
    /// normalised position, `[0, 1]^2` over the area, then with the heading
    /// `cos h, sin h`.
    pub poses: Vec<f32>,
    /// Images, CHW u8, `(n * 3 * 80 * 80)`.
    pub images: Vec<u8>,
}

impl Dataset {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.poses.len() / self.input_width()
    }

    /// The width of one decoder input: 2, or 4 with the heading.
    pub fn input_width(&self) -> usize {
        pose_input::input_width(self.pose_dim)
    }

    /// `true` when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Samples `[start, end)` as a new dataset (e.g. the train/val split).
    pub fn slice(&self, start: usize, end: usize) -> Dataset {
        let w = self.input_width();
        Dataset {
            world: self.world.clone(),
            class: self.class,
            pose_dim: self.pose_dim,
            poses_m: self.poses_m[start..end].to_vec(),
            headings: if self.headings.is_empty() {
                Vec::new()
            } else {
                self.headings[start..end].to_vec()
            },
            poses: self.poses[w * start..w * end].to_vec(),
            images: self.images[IMAGE_LEN * start..IMAGE_LEN * end].to_vec(),
        }
    }

    /// The decoder inputs of the samples `idx` as a `(n, input_width)` tensor.
    pub fn pose_batch(&self, idx: &[usize]) -> Result<Tensor> {
        let w = self.input_width();
        let v: Vec<f32> = idx
            .iter()
            .flat_map(|&i| self.poses[w * i..w * (i + 1)].iter().copied())
            .collect();
        Ok(Tensor::from_vec(v, (idx.len(), w), &Device::Cpu)?)
    }

    /// Images of the samples `idx` as a `(n, 3, 80, 80)` tensor in `[0, 1]`.
    pub fn image_batch(&self, idx: &[usize]) -> Result<Tensor> {
        let mut v = Vec::with_capacity(idx.len() * IMAGE_LEN);
        for &i in idx {
            v.extend(
                self.images[i * IMAGE_LEN..(i + 1) * IMAGE_LEN]
                    .iter()
                    .map(|&b| b as f32 / 255.0),
            );
        }
        Ok(Tensor::from_vec(v, (idx.len(), 3, 80, 80), &Device::Cpu)?)
    }
}

/// Where sample images come from.
pub trait FrameSource: Sync {
    /// Name of the world (cache key, checkpoint metadata).
    fn name(&self) -> &str;
    /// Class index.
    fn class(&self) -> usize;
    /// The allowed area (pose normalisation).
    fn area(&self) -> Area;
    /// A fingerprint of everything that determines the images (cache key).
    fn fingerprint(&self) -> String;
    /// The world as a checkpoint records it (name, class, area,
    /// fingerprint).
    fn world_info(&self) -> WorldInfo {
        WorldInfo {
            name: self.name().to_string(),
            class: self.class(),
            area: self.area(),
            fingerprint: self.fingerprint(),
        }
    }
    /// Coordinates of a sample's pose: 2 `(x, y)` (the default), or 3 when
    /// [`Self::sample_poses`] draws the heading too.
    fn pose_dim(&self) -> usize {
        POSITION_ONLY
    }
    /// `n` collision-free metric poses drawn from `rng`.
    fn sample_poses(&self, n: usize, rng: &mut ChaCha8Rng) -> Result<Vec<Pose>>;
    /// Renders `poses` into CHW u8 images, `out.len() == poses.len() * 19200`.
    fn render(&self, poses: &[Pose], out: &mut [u8]) -> Result<()>;
}

/// Frames from the env: teleport and render with `aifnav-env`.
#[derive(Debug, Clone)]
pub struct EnvSource {
    world: World,
    class: usize,
    quality: RenderQuality,
}

impl EnvSource {
    /// A source for `world` as class `class` (defaults to the world's own
    /// class index when `None`).
    pub fn new(world: World, class: Option<usize>, quality: RenderQuality) -> Result<Self> {
        let [c, h, w] = IMAGE_SHAPE;
        let px = world.camera().output_px;
        if px[0] as usize != w || px[1] as usize != h || c != 3 {
            return Err(AgentError::Invalid(format!(
                "world `{}` renders {}x{} frames; the networks need 80x80",
                world.name(),
                px[0],
                px[1]
            )));
        }
        let class = class.or(world.class_index()).unwrap_or(0);
        Ok(Self {
            world,
            class,
            quality,
        })
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The share of `ds`'s frames (at most `checked` of them, evenly
    /// spaced; `ds` sampled from this source) that show nothing of the
    /// world: a frame is empty when at most [`EMPTY_VIEW_MAX_CHANGED`] of its
    /// pixels differ by more than [`EMPTY_VIEW_PIXEL_TOLERANCE`] from the
    /// frame the same pose gives in the world without its objects (floor and
    /// sky only). A decoder cannot tell such poses apart.
    pub fn empty_view_share(&self, ds: &Dataset, checked: usize) -> Result<EmptyViews> {
        let n = ds.len();
        let picked: Vec<usize> = if n == 0 || checked == 0 {
            Vec::new()
        } else {
            let k = checked.min(n);
            (0..k).map(|i| i * n / k).collect()
        };
        let poses: Vec<Pose> = picked
            .iter()
            .map(|&i| {
                let [x, y] = ds.poses_m[i];
                let yaw = ds
                    .headings
                    .get(i)
                    .copied()
                    .unwrap_or(self.world.spec().start_yaw);
                Pose::new(x, y, yaw)
            })
            .collect();
        // A world needs an object: one a centimetre wide, 50 m under the floor.
        let mut spec = self.world.spec().clone();
        let mut hidden = self.world.objects()[0].clone();
        hidden.shape = Shape::Box {
            size: [0.01, 0.01, 0.01],
        };
        hidden.center = [self.area().x[0], self.area().y[0], -50.0];
        spec.objects = vec![hidden];
        spec.repeats.clear();
        let bare = EnvSource {
            world: World::from_spec(spec, self.world.origin())
                .map_err(aifnav_env::EnvError::from)?,
            class: self.class,
            quality: self.quality,
        };
        let mut frames = vec![0u8; poses.len() * IMAGE_LEN];
        bare.render(&poses, &mut frames)?;
        let empty = picked
            .iter()
            .zip(frames.chunks_exact(IMAGE_LEN))
            .filter(|&(&i, bare)| {
                let frame = &ds.images[i * IMAGE_LEN..(i + 1) * IMAGE_LEN];
                let pixels = IMAGE_LEN / 3;
                let changed = (0..pixels)
                    .filter(|&p| {
                        (0..3).any(|c| {
                            let k = c * pixels + p;
                            frame[k].abs_diff(bare[k]) > EMPTY_VIEW_PIXEL_TOLERANCE
                        })
                    })
                    .count();
                (changed as f64) <= EMPTY_VIEW_MAX_CHANGED * pixels as f64
            })
            .count();
        Ok(EmptyViews {
            empty,
            checked: picked.len(),
        })
    }

    /// An env on the world that renders at the source's quality: poses are
    /// checked and frames rendered through the env's public API.
    fn env(&self) -> Result<Env> {
        Ok(EnvBuilder::new(self.world.clone())
            .quality(self.quality)
            .build()?)
    }
}

/// A channel difference (of 255) up to which a pixel counts as unchanged
/// from the world without its objects (rendering noise, shading).
pub const EMPTY_VIEW_PIXEL_TOLERANCE: u8 = 8;

/// The share of changed pixels up to which a frame shows nothing of the
/// world (0.5%: 32 of the 6,400 pixels of an 80x80 frame).
pub const EMPTY_VIEW_MAX_CHANGED: f64 = 0.005;

/// The frames of a dataset that show nothing of the world
/// ([`EnvSource::empty_view_share`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EmptyViews {
    /// Frames that show nothing of the world.
    pub empty: usize,
    /// Frames checked.
    pub checked: usize,
}

impl EmptyViews {
    /// `empty / checked` (0 when nothing was checked).
    pub fn share(&self) -> f64 {
        if self.checked == 0 {
            0.0
        } else {
            self.empty as f64 / self.checked as f64
        }
    }
}

/// FNV-1a, a stable hash for cache keys.
pub(crate) fn fnv1a(s: &str) -> u64 {
    fnv1a_bytes(s.as_bytes())
}

/// FNV-1a of raw bytes (file identities).
pub(crate) fn fnv1a_bytes(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

impl FrameSource for EnvSource {
    fn name(&self) -> &str {
        self.world.name()
    }

    fn class(&self) -> usize {
        self.class
    }

    fn area(&self) -> Area {
        *self.world.area()
    }

    fn fingerprint(&self) -> String {
        format!("{:016x}-{:?}", fnv1a(&self.world.to_toml()), self.quality)
    }

    fn pose_dim(&self) -> usize {
        self.world.pose_dim()
    }

    fn sample_poses(&self, n: usize, rng: &mut ChaCha8Rng) -> Result<Vec<Pose>> {
        let env = self.env()?;
        let scene = env.scene();
        let area = self.area();
        let (sampling, start_yaw) = (self.world.reset_heading(), self.world.spec().start_yaw);
        let mut poses = Vec::with_capacity(n);
        let mut tries = 0usize;
        while poses.len() < n {
            tries += 1;
            if tries > 1000 * n.max(1) {
                return Err(AgentError::Invalid(format!(
                    "world `{}`: could not find {n} collision-free poses",
                    self.name()
                )));
            }
            let x = rng.random_range(area.x[0]..=area.x[1]);
            let y = rng.random_range(area.y[0]..=area.y[1]);
            // After the position, as in `Env::reset`: fixed-heading worlds
            // keep their random stream.
            let yaw = match sampling {
                HeadingSampling::Fixed => start_yaw,
                HeadingSampling::Uniform => rng.random_range(-PI..PI),
            };
            let pose = Pose::new(x, y, yaw);
            if scene.check_pose(pose).is_ok() {
                poses.push(pose);
            }
        }
        Ok(poses)
    }

    fn render(&self, poses: &[Pose], out: &mut [u8]) -> Result<()> {
        if out.len() != poses.len() * IMAGE_LEN {
            return Err(AgentError::Invalid(
                "render buffer has the wrong length".into(),
            ));
        }
        let chunk = poses
            .len()
            .div_ceil(4 * rayon::current_num_threads())
            .max(1);
        out.par_chunks_mut(chunk * IMAGE_LEN)
            .zip(poses.par_chunks(chunk))
            .try_for_each(|(buf, ps)| -> Result<()> {
                let mut env = self.env()?;
                let [h, w, _] = env.frame_shape();
                let mut frame = Frame::new(w, h);
                for (img, pose) in buf.chunks_exact_mut(IMAGE_LEN).zip(ps) {
                    // Only valid robot poses (a body that fits) are rendered.
                    env.scene()
                        .check_pose(*pose)
                        .map_err(aifnav_env::EnvError::from)?;
                    env.render_at(pose, &mut frame);
                    hwc_to_chw(&frame, img);
                }
                Ok(())
            })
    }
}

fn hwc_to_chw(frame: &Frame, out: &mut [u8]) {
    let plane = frame.width() * frame.height();
    for (i, px) in frame.as_bytes().chunks_exact(3).enumerate() {
        out[i] = px[0];
        out[plane + i] = px[1];
        out[2 * plane + i] = px[2];
    }
}

/// A smooth synthetic image source for tests: a coloured blob whose
/// position follows the pose, on a class-dependent background. Every pose
/// in the unit square is free.
#[derive(Debug, Clone)]
pub struct SyntheticSource {
    /// Class index (changes the colours).
    pub class: usize,
}

impl FrameSource for SyntheticSource {
    fn name(&self) -> &str {
        "synthetic"
    }

    fn class(&self) -> usize {
        self.class
    }

    fn area(&self) -> Area {
        Area {
            x: [0.0, 1.0],
            y: [0.0, 1.0],
        }
    }

    fn fingerprint(&self) -> String {
        format!("synthetic-{}", self.class)
    }

    fn sample_poses(&self, n: usize, rng: &mut ChaCha8Rng) -> Result<Vec<Pose>> {
        Ok((0..n)
            .map(|_| {
                Pose::new(
                    rng.random_range(0.0..=1.0),
                    rng.random_range(0.0..=1.0),
                    0.0,
                )
            })
            .collect())
    }

    fn render(&self, poses: &[Pose], out: &mut [u8]) -> Result<()> {
        let bg = if self.class == 0 {
            [40.0, 160.0, 60.0]
        } else {
            [120.0, 30.0, 40.0]
        };
        for (img, p) in out.chunks_exact_mut(IMAGE_LEN).zip(poses) {
            let (cx, cy) = (10.0 + 60.0 * p.x, 10.0 + 60.0 * p.y);
            for c in 0..3 {
                for y in 0..80 {
                    for x in 0..80 {
                        let d2 = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)) / 120.0;
                        let blob = 255.0 * (-d2).exp();
                        let v = bg[c] + (blob - bg[c]) * (-d2).exp();
                        img[(c * 80 + y) * 80 + x] = v.clamp(0.0, 255.0).round() as u8;
                    }
                }
            }
        }
        Ok(())
    }
}

/// Samples `n` poses with `seed` and renders them (or loads them from
/// `cache_dir` when an identical dataset was cached there before).
pub fn sample(
    source: &dyn FrameSource,
    n: usize,
    seed: u64,
    cache_dir: Option<&Path>,
) -> Result<Dataset> {
    let path = cache_dir.map(|d| cache_path(d, source, n, seed));
    if let Some(p) = &path
        && p.exists()
    {
        return load_cache(p, source, n, seed);
    }
    // One stream per world so that worlds do not share pose sequences.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(fnv1a(source.name()));
    let poses = source.sample_poses(n, &mut rng)?;
    let mut images = vec![0u8; n * IMAGE_LEN];
    source.render(&poses, &mut images)?;
    let area = source.area();
    let pose_dim = pose_input::check(source.pose_dim())?;
    let mut norm = Vec::with_capacity(pose_input::input_width(pose_dim) * n);
    for p in &poses {
        let [u, v] = area.normalize(p.x, p.y);
        if pose_dim == WITH_HEADING {
            norm.extend(pose_input::encode(&[u, v, p.yaw]));
        } else {
            norm.extend([u as f32, v as f32]);
        }
    }
    let ds = Dataset {
        world: source.name().to_string(),
        class: source.class(),
        pose_dim,
        poses_m: poses.iter().map(|p| [p.x, p.y]).collect(),
        headings: if pose_dim == WITH_HEADING {
            poses.iter().map(|p| p.yaw).collect()
        } else {
            Vec::new()
        },
        poses: norm,
        images,
    };
    if let Some(p) = &path {
        save_cache(p, source, &ds, seed)?;
    }
    Ok(ds)
}

fn cache_path(dir: &Path, source: &dyn FrameSource, n: usize, seed: u64) -> PathBuf {
    let key = fnv1a(&source.fingerprint());
    dir.join(format!(
        "{}-n{n}-seed{seed}-{key:016x}.safetensors",
        source.name()
    ))
}

fn expected_meta(source: &dyn FrameSource, n: usize, seed: u64) -> HashMap<String, String> {
    let mut meta = HashMap::from([
        (
            "format".to_string(),
            format!("aifnav-dataset-{CACHE_VERSION}"),
        ),
        ("world".to_string(), source.name().to_string()),
        ("class".to_string(), source.class().to_string()),
        ("fingerprint".to_string(), source.fingerprint()),
        ("n".to_string(), n.to_string()),
        ("seed".to_string(), seed.to_string()),
    ]);
    // Only with the heading, so 2-DoF caches stay byte for byte what they were.
    if source.pose_dim() != POSITION_ONLY {
        meta.insert("pose_dim".to_string(), source.pose_dim().to_string());
    }
    meta
}

fn save_cache(path: &Path, source: &dyn FrameSource, ds: &Dataset, seed: u64) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| AgentError::File {
            path: dir.display().to_string(),
            message: format!("cannot create cache directory: {e}"),
        })?;
    }
    let n = ds.len();
    let metric: Vec<f64> = ds.poses_m.iter().flatten().copied().collect();
    let mut entries = vec![
        Entry::f32("poses", vec![n, ds.input_width()], &ds.poses),
        Entry::f64("poses_m", vec![n, 2], &metric),
        Entry::u8("images", vec![n, 3, 80, 80], &ds.images),
    ];
    if ds.pose_dim == WITH_HEADING {
        entries.push(Entry::f64("headings", vec![n], &ds.headings));
    }
    write_file(path, &entries, expected_meta(source, n, seed))
}

fn load_cache(path: &Path, source: &dyn FrameSource, n: usize, seed: u64) -> Result<Dataset> {
    let (mut tensors, meta) = read_file(path)?;
    let err = |m: String| AgentError::File {
        path: path.display().to_string(),
        message: m,
    };
    for (k, v) in expected_meta(source, n, seed) {
        if meta.get(&k) != Some(&v) {
            return Err(err(format!(
                "cache metadata `{k}` is {:?}, expected `{v}`",
                meta.get(&k)
            )));
        }
    }
    let mut take = |name: &str, dims: &[usize]| {
        tensors
            .remove(name)
            .filter(|t| t.dims == dims)
            .ok_or_else(|| {
                err(format!(
                    "missing or mis-shaped tensor `{name}` (expected {dims:?})"
                ))
            })
    };
    let pose_dim = pose_input::check(source.pose_dim())?;
    let width = pose_input::input_width(pose_dim);
    let poses = take("poses", &[n, width])?.to_f32().map_err(&err)?;
    let metric = take("poses_m", &[n, 2])?.to_f64().map_err(&err)?;
    let images = take("images", &[n, 3, 80, 80])?.into_u8().map_err(&err)?;
    let headings = if pose_dim == WITH_HEADING {
        take("headings", &[n])?.to_f64().map_err(&err)?
    } else {
        Vec::new()
    };
    Ok(Dataset {
        world: source.name().to_string(),
        class: source.class(),
        pose_dim,
        poses_m: metric.chunks_exact(2).map(|c| [c[0], c[1]]).collect(),
        headings,
        poses,
        images,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_samples_and_cache_round_trip() {
        let src = SyntheticSource { class: 1 };
        let a = sample(&src, 12, 5, None).unwrap();
        let b = sample(&src, 12, 5, None).unwrap();
        assert_eq!(a, b);
        let c = sample(&src, 12, 6, None).unwrap();
        assert_ne!(a.poses, c.poses);
        let dir = std::env::temp_dir().join(format!("aifnav-ds-test-{}", std::process::id()));
        let first = sample(&src, 12, 5, Some(&dir)).unwrap();
        let cached = sample(&src, 12, 5, Some(&dir)).unwrap();
        assert_eq!(first, a);
        assert_eq!(cached, a);
        // A corrupt cache is an error naming the file, not a panic.
        let path = cache_path(&dir, &src, 12, 5);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        match sample(&src, 12, 5, Some(&dir)) {
            Err(AgentError::File { path: p, .. }) => assert!(p.ends_with(".safetensors")),
            other => panic!("expected a file error, got {other:?}"),
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn env_poses_are_collision_free_and_in_the_area() {
        let world = World::builtin("squares").unwrap();
        let src = EnvSource::new(world.clone(), None, RenderQuality::Fast).unwrap();
        let ds = sample(&src, 8, 1, None).unwrap();
        let scene = aifnav_env::Scene::new(&world);
        assert_eq!(ds.len(), 8);
        for (p, n) in ds.poses_m.iter().zip(ds.poses.chunks_exact(2)) {
            assert!(
                scene
                    .check_pose(Pose::new(p[0], p[1], world.spec().start_yaw))
                    .is_ok()
            );
            assert!((0.0..=1.0).contains(&n[0]) && (0.0..=1.0).contains(&n[1]));
        }
        assert_eq!(ds, sample(&src, 8, 1, None).unwrap());
        assert_eq!((ds.pose_dim, ds.input_width()), (2, 2));
        assert!(ds.headings.is_empty());
    }

    #[test]
    fn uniform_heading_worlds_sample_and_encode_the_heading() {
        // Squares with the heading sampled at reset (pose_dim 3).
        let mut spec = World::builtin("squares").unwrap().spec().clone();
        spec.name = "squares_heading".into();
        spec.reset_heading = HeadingSampling::Uniform;
        let world = World::from_spec(spec, "test").unwrap();
        assert_eq!(world.pose_dim(), 3);
        let src = EnvSource::new(world.clone(), None, RenderQuality::Fast).unwrap();
        let dir = std::env::temp_dir().join(format!("aifnav-ds3-test-{}", std::process::id()));
        let ds = sample(&src, 8, 1, Some(&dir)).unwrap();
        assert_eq!((ds.pose_dim, ds.input_width(), ds.len()), (3, 4, 8));
        assert_eq!((ds.poses.len(), ds.headings.len()), (32, 8));
        let scene = aifnav_env::Scene::new(&world);
        let area = world.area();
        for ((p, &h), u) in ds
            .poses_m
            .iter()
            .zip(&ds.headings)
            .zip(ds.poses.chunks_exact(4))
        {
            assert!((-PI..PI).contains(&h), "{h}");
            assert!(scene.check_pose(Pose::new(p[0], p[1], h)).is_ok());
            let [nu, nv] = area.normalize(p[0], p[1]);
            let want = [nu as f32, nv as f32, h.cos() as f32, h.sin() as f32];
            assert_eq!(u, want);
        }
        // Headings are drawn, not the world's start_yaw; they spread.
        let spread = ds.headings.iter().fold(0.0f64, |m, h| m.max(h.abs()));
        assert!(spread > 1.0, "{:?}", ds.headings);
        assert_eq!(ds.pose_batch(&[0, 3]).unwrap().dims(), &[2, 4]);
        let half = ds.slice(2, 5);
        assert_eq!((half.len(), half.headings[0]), (3, ds.headings[2]));
        // The cache round-trips the heading and is keyed apart from the
        // fixed-heading world's (the world file differs).
        assert_eq!(sample(&src, 8, 1, Some(&dir)).unwrap(), ds);
        let fixed = EnvSource::new(
            World::builtin("squares").unwrap(),
            None,
            RenderQuality::Fast,
        );
        assert_ne!(fixed.unwrap().fingerprint(), src.fingerprint());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
