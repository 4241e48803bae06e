//! Kinematics speed on the paper's arm (docs/robot.toml, spot-weld-fsvm-2020
//! Table 1): forward kinematics of one joint vector, and the closed-form
//! inverse kinematics of one pose with every branch (up to 8, each flagged
//! against the limits and the singularities), both through `ik::solve`
//! (allocating its result) and `ik::solve_into` (a caller's buffer, the
//! geometry precomputed, no allocation).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use motion::dh::Arm;
use motion::ik;

/// The arm of docs/robot.toml, the file the commands read.
fn paper_arm() -> Option<Arm> {
    infer::motion::robot::read_dh(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/robot.toml")).ok()
}

fn bench(c: &mut Criterion) {
    let Some(arm) = paper_arm() else {
        eprintln!("motion_ik bench: docs/robot.toml did not load");
        return;
    };
    let Ok(g) = ik::geometry(&arm) else {
        eprintln!("motion_ik bench: the arm is outside the closed form's class");
        return;
    };
    // A pose near the base axis, in reach of both shoulders: all 8 branches.
    let q = [0.4, -0.5, 1.2, 0.5, 0.8, -0.6];
    let pose = arm.fk(&q);
    let mut buf = Vec::with_capacity(8);
    if ik::solve_into(&arm, &g, &pose, &mut buf).map(|()| buf.len()).unwrap_or(0) != 8 {
        eprintln!("motion_ik bench: expected 8 branches");
    }
    c.bench_function("fk (6 joints, the paper arm)", |b| b.iter(|| black_box(arm.fk(black_box(&q)))));
    c.bench_function("ik all 8 branches (solve)", |b| b.iter(|| black_box(ik::solve(&arm, black_box(&pose)).ok())));
    c.bench_function("ik all 8 branches (solve_into, no allocation)", |b| {
        b.iter(|| {
            let r = ik::solve_into(&arm, &g, black_box(&pose), &mut buf);
            black_box((r.is_ok(), buf.len()))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
