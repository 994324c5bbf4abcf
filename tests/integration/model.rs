//! Vehicle model: discretisation check values and parameter validation.

use trri::model::{Discrete, Vehicle};

use crate::common::rel_diff;

#[test]
fn golden_car_st_pr_match_published_check_values() {
    let d = Discrete::new(&Vehicle::golden_car(), 80.0 / 3.6, 0.25);
    let st = [
        [0.9966071, 0.01091514, -0.002083274, 0.0003190145],
        [-0.5563044, 0.9438768, -0.8324718, 0.05064701],
        [0.02153176, 0.002126763, 0.7508714, 0.008221888],
        [3.335013, 0.3376467, -39.12762, 0.4347564],
    ];
    let pr = [0.005476107, 1.388776, 0.2275968, 35.79262];
    let mut worst: f64 = 0.0;
    for i in 0..4 {
        for j in 0..4 {
            let e = rel_diff(d.st[i][j], st[i][j], 0.0);
            worst = worst.max(e);
            assert!(e < 1e-4, "ST[{i}][{j}] = {} vs published {} (rel {e:.2e})", d.st[i][j], st[i][j]);
        }
    }
    // The published PR1 (0.005476107) carries the report's rounding; the exact
    // f64 value is 0.0054762056, within 2e-5 of it.
    assert!(rel_diff(d.pr[0], 0.0054762056, 0.0) < 1e-7, "PR1 = {}", d.pr[0]);
    for i in 0..4 {
        let e = rel_diff(d.pr[i], pr[i], 0.0);
        worst = worst.max(e);
        assert!(e < 1e-4, "PR[{i}] = {} vs published {} (rel {e:.2e})", d.pr[i], pr[i]);
    }
    eprintln!("golden car ST/PR at 0.25 m: worst relative deviation from the published values {worst:.1e}");
}

#[test]
fn pr_equals_a_inverse_st_minus_i_b() {
    // Independent check of the augmented-exponential PR: solve A·PR = (ST − I)·B.
    for name in ["golden_car", "trri_truck", "todd_truck"] {
        let v = Vehicle::preset(name).unwrap();
        let d = Discrete::new(&v, 15.0, 0.1);
        let (a, b) = v.state_space();
        let mut rhs = [0.0; 4];
        for i in 0..4 {
            for j in 0..4 {
                let st_minus_i = d.st[i][j] - if i == j { 1.0 } else { 0.0 };
                rhs[i] += st_minus_i * b[j];
            }
        }
        for i in 0..4 {
            let lhs: f64 = (0..4).map(|j| a[i][j] * d.pr[j]).sum();
            assert!(
                (lhs - rhs[i]).abs() < 1e-9 * rhs.iter().map(|x| x.abs()).fold(1e-12, f64::max),
                "{name}: row {i}: {lhs} vs {}",
                rhs[i]
            );
        }
    }
}

#[test]
fn impossible_vehicles_are_rejected_with_the_key() {
    let e = Vehicle::new("soft", -1.0, 118.0, 4.7, 0.146, 4536.0).unwrap_err().to_string();
    assert!(e.contains("soft") && e.contains("k1"), "{e}");
    let e = Vehicle::new("x", 200.0, 118.0, 4.7, 0.0, 4536.0).unwrap_err().to_string();
    assert!(e.contains("mu"), "{e}");
    let e = Vehicle::preset("tank").unwrap_err().to_string();
    assert!(e.contains("tank") && e.contains("golden_car"), "{e}");
}
