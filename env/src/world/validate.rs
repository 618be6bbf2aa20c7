//! What a parsed world spec may still get wrong: every value checked
//! against its range, with the field named in the error.

use super::*;

/// Checks every value a parsed spec may still get wrong.
pub(super) fn validate(spec: &WorldSpec, origin: &str) -> Result<(), WorldError> {
    let bad = |field: String, message: String| WorldError::Invalid {
        origin: origin.to_string(),
        field,
        message,
    };
    let finite = |field: &str, v: &[f64]| -> Result<(), WorldError> {
        match v.iter().find(|x| !x.is_finite() || x.abs() > MAX_COORD) {
            Some(x) => Err(bad(
                field.to_string(),
                format!("{x} is not a finite value within +-{MAX_COORD}"),
            )),
            None => Ok(()),
        }
    };
    let positive = |field: &str, v: &[f64]| -> Result<(), WorldError> {
        finite(field, v)?;
        match v.iter().find(|x| **x <= 0.0) {
            Some(x) => Err(bad(field.to_string(), format!("{x} must be > 0"))),
            None => Ok(()),
        }
    };

    if spec.name.trim().is_empty() {
        return Err(bad("name".into(), "must not be empty".into()));
    }
    if let Some(c) = spec.class_index
        && c > MAX_CLASS_INDEX
    {
        return Err(bad(
            "class_index".into(),
            format!("{c} exceeds the limit of {MAX_CLASS_INDEX}"),
        ));
    }
    finite("start_yaw", &[spec.start_yaw])?;
    for (axis, r) in [("area.x", spec.area.x), ("area.y", spec.area.y)] {
        finite(axis, &r)?;
        if r[0] >= r[1] {
            return Err(bad(
                axis.into(),
                format!("minimum {} must be below maximum {}", r[0], r[1]),
            ));
        }
    }
    positive("robot.size", &spec.robot.size)?;
    let (w, h) = spec.area.extent();
    if spec.robot.size[0].max(spec.robot.size[1]) > w.min(h) {
        return Err(bad(
            "robot.size".into(),
            "the robot does not fit in the area".into(),
        ));
    }

    let cam = &spec.camera;
    finite("camera.offset", &cam.offset)?;
    finite("camera.pitch", &[cam.pitch])?;
    if cam.pitch.abs() >= std::f64::consts::FRAC_PI_2 {
        return Err(bad(
            "camera.pitch".into(),
            "must be within (-pi/2, pi/2)".into(),
        ));
    }
    if !(cam.hfov.is_finite() && cam.hfov > 0.0 && cam.hfov < std::f64::consts::PI - 1e-3) {
        return Err(bad(
            "camera.hfov".into(),
            format!("{} must be within (0, pi)", cam.hfov),
        ));
    }
    if cam.sensor_px.iter().any(|&p| p == 0 || p > 16384) {
        return Err(bad(
            "camera.sensor_px".into(),
            "each side must be within 1..=16384".into(),
        ));
    }
    if cam.crop_rows == 0 || cam.crop_rows > cam.sensor_px[1] {
        return Err(bad(
            "camera.crop_rows".into(),
            format!("must be within 1..={}", cam.sensor_px[1]),
        ));
    }
    if cam.output_px.iter().any(|&p| p == 0 || p > MAX_OUTPUT_PX) {
        return Err(bad(
            "camera.output_px".into(),
            format!("each side must be within 1..={MAX_OUTPUT_PX}"),
        ));
    }

    if spec.objects.is_empty() {
        return Err(bad(
            "objects".into(),
            "a world needs at least one object (the camera would see a blank image)".into(),
        ));
    }
    if spec.objects.len() > MAX_OBJECTS {
        return Err(bad(
            "objects".into(),
            format!(
                "{} objects exceed the limit of {MAX_OBJECTS}",
                spec.objects.len()
            ),
        ));
    }
    let object = |o: &ObjectSpec, at: &str| -> Result<(), WorldError> {
        let f = |k: &str| format!("{at}.{k}");
        finite(&f("center"), &o.center)?;
        finite(&f("rpy"), &o.rpy)?;
        match o.shape {
            Shape::Box { size } => positive(&f("size"), &size),
            Shape::Cylinder { radius, length } => {
                positive(&f("radius"), &[radius])?;
                positive(&f("length"), &[length])
            }
        }
    };
    for (i, o) in spec.objects.iter().enumerate() {
        object(o, &format!("objects[{i}]"))?;
    }
    let mut total = spec.objects.len();
    for (r, rep) in spec.repeats.iter().enumerate() {
        let at = |k: &str| format!("repeats[{r}].{k}");
        if rep.objects.is_empty() {
            return Err(bad(
                at("objects"),
                "a repeat needs at least one object".into(),
            ));
        }
        if !(2..=MAX_OBJECTS).contains(&rep.count) {
            return Err(bad(
                at("count"),
                format!("{} must be within 2..={MAX_OBJECTS}", rep.count),
            ));
        }
        finite(&at("step"), &rep.step)?;
        for (j, o) in rep.objects.iter().enumerate() {
            object(o, &at(&format!("objects[{j}]")))?;
        }
        total = total.saturating_add(rep.count.saturating_mul(rep.objects.len()));
        if total > MAX_OBJECTS {
            return Err(bad(
                at("count"),
                format!("the repeated objects make more than the limit of {MAX_OBJECTS}"),
            ));
        }
        // The last copy's centres must stay within the coordinate limit too.
        let last = (rep.count - 1) as f64;
        for (j, o) in rep.objects.iter().enumerate() {
            let c: [f64; 3] = std::array::from_fn(|i| o.center[i] + last * rep.step[i]);
            finite(&at(&format!("objects[{j}].center (last copy)")), &c)?;
        }
        if let Some((extent, step)) = rep.overlap() {
            return Err(bad(
                at("step"),
                format!(
                    "the copies overlap: the group's bounding box is {extent:?} m and the step \
                     {step:?} m is shorter than it along every axis (repeated features must \
                     not overlap)"
                ),
            ));
        }
    }
    Ok(())
}
