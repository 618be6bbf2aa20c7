//! Saves the camera frame of every built-in world at several poses, plus a
//! contact sheet of all of them (rows: worlds, columns: poses).
//!
//! ```text
//! cargo run --release --example render_worlds -- [OUT_DIR]
//! ```

use aifnav::env::{EnvBuilder, Frame, Pose, World, world::BUILTIN_WORLDS};
use image::{RgbImage, imageops};

fn main() -> anyhow::Result<()> {
    let out = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or("frames".into()));
    std::fs::create_dir_all(&out)?;
    let half_pi = std::f64::consts::FRAC_PI_2;
    let poses = [
        Pose::new(0.0, 0.0, half_pi),
        Pose::new(-6.0, -6.0, half_pi),
        Pose::new(6.0, -6.0, half_pi),
        Pose::new(-3.211, 6.513, half_pi),
        Pose::new(5.0, 5.0, half_pi),
        Pose::new(0.0, 0.0, -half_pi),
    ];
    let scale = 2;
    let mut sheet = None;
    for (row, name) in BUILTIN_WORLDS.iter().enumerate() {
        let world = World::builtin(name)?;
        let mut env = EnvBuilder::new(world).build()?;
        let [h, w, _] = env.frame_shape();
        let mut frame = Frame::new(w, h);
        for (col, pose) in poses.iter().enumerate() {
            env.scene().check_pose(*pose)?;
            env.render_at(pose, &mut frame);
            let (w, h) = (frame.width() as u32, frame.height() as u32);
            let img = RgbImage::from_raw(w, h, frame.as_bytes().to_vec()).expect("frame size");
            let path = out.join(format!("{name}_{col}.png"));
            img.save(&path)?;
            let sheet = sheet.get_or_insert_with(|| {
                RgbImage::new(w * scale * poses.len() as u32, h * scale * 3)
            });
            let big = imageops::resize(&img, w * scale, h * scale, imageops::FilterType::Nearest);
            imageops::replace(
                sheet,
                &big,
                (col as u32 * w * scale) as i64,
                (row as u32 * h * scale) as i64,
            );
        }
    }
    if let Some(sheet) = sheet {
        let path = out.join("contact_sheet.png");
        sheet.save(&path)?;
        println!("wrote {} frames and {}", 3 * poses.len(), path.display());
    }
    Ok(())
}
