//! Tests of the hand-eye fits: exact synthetic poses and profiles, noisy ones
//! against the issue's bounds, and the degenerate sets that must be refused.
use super::*;

type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

/// A seeded generator for test data (SplitMix64, Box–Muller).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn gauss(&mut self) -> f64 {
        let (a, b) = (self.next().max(1e-300), self.next());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

fn truth_x() -> Pose {
    Pose { rotation: Rotation3::from_euler_angles(0.3, -0.2, 2.1), translation: Vector3::new(25.0, -31.0, 110.0) }
}

/// Robot poses looking at a board placed at `w` (in the base), tilted
/// about random axes (`axis_z_only`: about the base z only).
fn target_set(rng: &mut Rng, n: usize, axis_z_only: bool) -> (Vec<Pose>, Vec<Pose>, Pose) {
    let x = truth_x();
    let w = Pose {
        rotation: Rotation3::from_euler_angles(std::f64::consts::PI, 0.05, 0.4),
        translation: Vector3::new(600.0, 20.0, 10.0),
    };
    let (mut tools, mut cams) = (Vec::new(), Vec::new());
    for _ in 0..n {
        let rot = if axis_z_only {
            Rotation3::from_axis_angle(&Vector3::z_axis(), rng.uniform(-0.8, 0.8))
        } else {
            Rotation3::from_euler_angles(rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-1.5, 1.5))
        };
        let c = Pose {
            rotation: rot,
            translation: Vector3::new(rng.uniform(-15.0, 15.0), rng.uniform(-15.0, 15.0), rng.uniform(80.0, 120.0)),
        };
        // T X C = W  =>  T = W C⁻¹ X⁻¹.
        tools.push(w.compose(&c.inverse()).compose(&x.inverse()));
        cams.push(c);
    }
    (tools, cams, w)
}

fn board() -> Vec<Vec3> {
    let mut v = Vec::new();
    for j in 0..8 {
        for i in 0..11 {
            v.push(Vector3::new(i as f64 * 3.5, j as f64 * 3.5, 0.0));
        }
    }
    v
}

#[test]
fn exact_target_poses_give_the_true_transform() -> TestResult {
    let mut rng = Rng(11);
    let (tools, cams, _) = target_set(&mut rng, 8, false);
    let r = target_hand_eye(&tools, &cams, &board(), &HandEyeParams::default())?;
    let x = truth_x();
    for p in [r.closed_form, r.tool_from_camera] {
        assert!(rotation_angle_deg(&p.rotation, &x.rotation) < 1e-9, "{p:?}");
        assert!((p.translation - x.translation).norm() < 1e-9, "{p:?}");
    }
    assert!(r.rms_mm < 1e-9);
    Ok(())
}

#[test]
fn noisy_target_poses_stay_within_their_noise() -> TestResult {
    let mut rng = Rng(12);
    let (tools, mut cams, _) = target_set(&mut rng, 20, false);
    // PnP-like noise: 0.02° of rotation, 0.02 mm across and 0.05 mm along the depth.
    for c in &mut cams {
        let w = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * 0.02f64.to_radians();
        let t = Vector3::new(0.02 * rng.gauss(), 0.02 * rng.gauss(), 0.05 * rng.gauss());
        *c = Pose { rotation: Rotation3::new(w) * c.rotation, translation: c.translation + t };
    }
    let r = target_hand_eye(&tools, &cams, &board(), &HandEyeParams::default())?;
    let x = truth_x();
    let rot = rotation_angle_deg(&r.tool_from_camera.rotation, &x.rotation);
    let tr = (r.tool_from_camera.translation - x.translation).norm();
    let (srot, str_) = (r.rotation_std_deg.ok_or("no jackknife")?, r.translation_std_mm.ok_or("no jackknife")?);
    eprintln!("noisy target poses: rotation {rot}° (jackknife {srot}°), translation {tr} mm (jackknife {str_} mm)");
    assert!(rot < 0.05 && tr < 0.2, "rotation {rot}°, translation {tr} mm");
    // The jackknife is of the size of the error.
    assert!(rot < 4.0 * srot && tr < 4.0 * str_ && srot < 0.05 && str_ < 0.2, "std {srot}° {str_} mm");
    assert!(r.rms_mm > 0.01 && r.rms_mm < 0.2, "rms {}", r.rms_mm);
    Ok(())
}

#[test]
fn parallel_axes_and_too_few_poses_are_errors() -> TestResult {
    let mut rng = Rng(13);
    let (tools, cams, _) = target_set(&mut rng, 10, true);
    let e = target_hand_eye(&tools, &cams, &board(), &HandEyeParams::default()).err().map(|e| e.to_string());
    assert!(e.as_deref().is_some_and(|e| e.contains("parallel axes")), "{e:?}");
    let (tools, cams, _) = target_set(&mut rng, 2, false);
    let e = target_hand_eye(&tools, &cams, &board(), &HandEyeParams::default()).err().map(|e| e.to_string());
    assert!(e.as_deref().is_some_and(|e| e.contains("at least 3")), "{e:?}");
    Ok(())
}

fn plane() -> LaserPlane {
    let i = 30f64.to_radians();
    let n = Vector3::new(0.0, -i.cos(), i.sin());
    LaserPlane { name: "main".into(), normal: [n.x, n.y, n.z], d_mm: n.dot(&Vector3::new(0.0, 1.0, 100.0)) }
}

#[test]
fn the_plane_frame_is_right_handed_and_round_trips() -> TestResult {
    let f = PlaneFrame::of(&plane())?;
    assert!((f.x_axis.cross(&f.z_axis) - f.normal).norm() < 1e-12);
    assert!(f.z_axis.z > 0.0 && f.x_axis.x > 0.0);
    let p = f.to_camera([3.0, 40.0]);
    assert!(plane().distance(&p).abs() < 1e-12);
    let q = f.to_plane(&p);
    assert!((q[0] - 3.0).abs() < 1e-12 && (q[1] - 40.0).abs() < 1e-12);
    Ok(())
}

#[test]
fn a_circle_arc_is_fitted_exactly_and_an_outlier_rejected() -> TestResult {
    let mut pts: Vec<[f64; 2]> = (0..100)
        .map(|k| {
            let t = -1.0 + 2.0 * k as f64 / 99.0;
            [2.0 + 7.0 * t.sin(), 90.0 - 7.0 * t.cos()]
        })
        .collect();
    let (c, kept) = fit_circle(&pts).ok_or("no circle")?;
    assert!((c.centre[0] - 2.0).abs() < 1e-9 && (c.centre[1] - 90.0).abs() < 1e-9 && (c.radius - 7.0).abs() < 1e-9);
    assert!(kept.iter().all(|k| *k));
    let mut rng = Rng(3);
    for p in &mut pts {
        p[1] += 0.01 * rng.gauss();
    }
    if let Some(p) = pts.get_mut(50) {
        p[1] += 2.0;
    }
    let (c, kept) = fit_circle(&pts).ok_or("no circle")?;
    assert!(!kept.get(50).copied().unwrap_or(true));
    assert!((c.radius - 7.0).abs() < 0.02, "{c:?}");
    assert!(fit_circle(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]).is_none());
    Ok(())
}

/// Profiles of a sphere at translation-only and rotated robot poses,
/// the visible arc (the side facing the plane's origin), with `noise` mm
/// along z.
fn sphere_set(rng: &mut Rng, noise: f64, rotated: usize) -> Result<(Vec<SphereProfile>, PlaneFrame)> {
    let frame = PlaneFrame::of(&plane())?;
    let x = truth_x();
    let radius = 12.7;
    let sb = Vector3::new(650.0, -40.0, 12.7);
    let r_cam0 = Rotation3::from_euler_angles(std::f64::consts::PI, 0.0, 0.3);
    let mut out = Vec::new();
    for k in 0..(6 + rotated) {
        let r_cam = if k < 6 {
            r_cam0
        } else {
            Rotation3::from_euler_angles(rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-0.5, 0.5))
                * r_cam0
        };
        let offset = if rng.next() < 0.5 { -1.0 } else { 1.0 } * rng.uniform(2.0, 9.0);
        let c = frame.to_camera([rng.uniform(-8.0, 8.0), rng.uniform(90.0, 130.0)]);
        let s = c + frame.normal * offset;
        // base_from_camera puts the sphere at s: (R, sb − R s); the tool is that times X⁻¹.
        let base_from_camera = Pose { rotation: r_cam, translation: sb - r_cam * s };
        let base_from_tool = base_from_camera.compose(&x.inverse());
        let r = (radius * radius - offset * offset).sqrt();
        let cc = frame.to_plane(&c);
        let points = (0..200)
            .map(|j| {
                let t = -1.1 + 2.2 * j as f64 / 199.0;
                [cc[0] + r * t.sin(), cc[1] - r * t.cos() + noise * rng.gauss()]
            })
            .collect();
        out.push(SphereProfile { name: format!("sphere_{k:03}.csv"), points, base_from_tool });
    }
    Ok((out, frame))
}

#[test]
fn exact_sphere_profiles_give_the_true_transform() -> TestResult {
    let mut rng = Rng(21);
    let (profiles, frame) = sphere_set(&mut rng, 0.0, 6)?;
    let r = sphere_hand_eye(&profiles, &frame, 12.7, &HandEyeParams::default())?;
    let x = truth_x();
    for p in [r.hand_eye.closed_form, r.hand_eye.tool_from_camera] {
        assert!(rotation_angle_deg(&p.rotation, &x.rotation) < 1e-9, "{p:?}");
        assert!((p.translation - x.translation).norm() < 1e-9, "{p:?}");
    }
    assert!((r.centre_base_mm - Vector3::new(650.0, -40.0, 12.7)).norm() < 1e-9);
    assert_eq!(r.profiles.iter().filter(|p| p.translation_only).count(), 6);
    Ok(())
}

#[test]
fn noisy_sphere_profiles_meet_the_issue_bound() -> TestResult {
    let mut rng = Rng(22);
    let (profiles, frame) = sphere_set(&mut rng, 0.02, 10)?;
    let r = sphere_hand_eye(&profiles, &frame, 12.7, &HandEyeParams::default())?;
    let x = truth_x();
    let rot = rotation_angle_deg(&r.hand_eye.tool_from_camera.rotation, &x.rotation);
    let tr = (r.hand_eye.tool_from_camera.translation - x.translation).norm();
    eprintln!(
        "noisy sphere: rotation {rot}° (jackknife {:?}), translation {tr} mm (jackknife {:?}), closed form {}° {} mm, rms {} mm",
        r.hand_eye.rotation_std_deg,
        r.hand_eye.translation_std_mm,
        rotation_angle_deg(&r.hand_eye.closed_form.rotation, &x.rotation),
        (r.hand_eye.closed_form.translation - x.translation).norm(),
        r.hand_eye.rms_mm
    );
    assert!(rot < 0.05 && tr < 0.1, "rotation {rot}°, translation {tr} mm");
    // Noise along z, seen along the surface normal: below 0.02 mm, not far below.
    assert!(r.hand_eye.rms_mm > 0.01 && r.hand_eye.rms_mm < 0.02, "rms {}", r.hand_eye.rms_mm);
    assert!(r.hand_eye.rotation_std_deg.is_some_and(|s| s > 0.0 && s < 0.05));
    Ok(())
}

#[test]
fn sphere_sets_without_the_needed_moves_are_errors() -> TestResult {
    let mut rng = Rng(23);
    // No rotated poses: the translation is not determined.
    let (profiles, frame) = sphere_set(&mut rng, 0.0, 0)?;
    let e = sphere_hand_eye(&profiles, &frame, 12.7, &HandEyeParams::default()).err().map(|e| e.to_string());
    assert!(e.as_deref().is_some_and(|e| e.contains("undetermined")), "{e:?}");
    // Rotated poses only: no translation-only moves.
    let (profiles, frame) = sphere_set(&mut rng, 0.0, 8)?;
    let rotated: Vec<SphereProfile> = profiles.into_iter().skip(6).collect();
    let e = sphere_hand_eye(&rotated, &frame, 12.7, &HandEyeParams::default()).err().map(|e| e.to_string());
    assert!(e.as_deref().is_some_and(|e| e.contains("translation-only")), "{e:?}");
    // A diameter too small for the circles.
    let (profiles, frame) = sphere_set(&mut rng, 0.0, 4)?;
    let e = sphere_hand_eye(&profiles, &frame, 5.0, &HandEyeParams::default()).err().map(|e| e.to_string());
    assert!(e.as_deref().is_some_and(|e| e.contains("diameter")), "{e:?}");
    Ok(())
}
