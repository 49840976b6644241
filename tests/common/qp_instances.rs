//! Random instances of the 3-variable QP `min |u - u*|^2 s.t. g_k^T u >= h_k` (at most four
//! rows), shared by `tests/control_qp_vs_clarabel.rs` and `benches/control.rs`.
#![allow(dead_code)] // each user takes the generators it needs

use nalgebra::Vector3;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use skyhook::control::Qp3;

pub type V = Vector3<f64>;

/// One QP: the target u* and the rows (g_k, h_k).
#[derive(Debug, Clone)]
pub struct Instance {
    pub target: V,
    pub rows: Vec<(V, f64)>,
    pub kind: Kind,
}

impl Instance {
    /// The instance as a [`Qp3`].
    pub fn to_qp(&self) -> Qp3 {
        let mut qp = Qp3::new(self.target).unwrap();
        for (g, h) in &self.rows {
            qp.push(*g, *h).unwrap();
        }
        qp
    }

    /// An instance of `rows` in random order with `target` (or a random one).
    fn shuffled(
        rng: &mut ChaCha8Rng,
        mut rows: Vec<(V, f64)>,
        target: Option<V>,
        kind: Kind,
    ) -> Instance {
        for i in (1..rows.len()).rev() {
            let j = rng.random_range(0..=i);
            rows.swap(i, j);
        }
        let target = target.unwrap_or_else(|| vec_in(rng, 2.0));
        Instance { target, rows, kind }
    }
}

/// How an instance was built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Random,
    ActiveSet(usize),
    Infeasible,
    OnlyZero,
    Degenerate,
}

/// A random unit vector.
pub fn unit(rng: &mut ChaCha8Rng) -> V {
    loop {
        let v = V::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.2 && n <= 1.0 {
            return v / n;
        }
    }
}

/// A random vector in the cube [-r, r]^3.
pub fn vec_in(rng: &mut ChaCha8Rng, r: f64) -> V {
    V::new(
        rng.random_range(-r..r),
        rng.random_range(-r..r),
        rng.random_range(-r..r),
    )
}

/// A row scale between 0.1 and 10 (the solver must not care).
pub fn scale(rng: &mut ChaCha8Rng) -> f64 {
    10f64.powf(rng.random_range(-1.0..1.0))
}

/// Unit normals that are well independent (|det| > 0.2 for three, angle > ~12 deg for two).
pub fn independent(rng: &mut ChaCha8Rng, n: usize) -> Vec<V> {
    loop {
        let v: Vec<V> = (0..n).map(|_| unit(rng)).collect();
        let ok = match n {
            0 | 1 => true,
            2 => v[0].cross(&v[1]).norm() > 0.2,
            _ => v[0].dot(&v[1].cross(&v[2])).abs() > 0.2,
        };
        if ok {
            return v;
        }
    }
}

/// Zero to four random rows.
pub fn random_instance(rng: &mut ChaCha8Rng) -> Instance {
    let m = rng.random_range(0..=4);
    let rows = (0..m)
        .map(|_| {
            let s = scale(rng);
            (unit(rng) * s, rng.random_range(-1.0..1.0) * s)
        })
        .collect();
    Instance::shuffled(rng, rows, None, Kind::Random)
}

/// Feasible, with a known optimum `u_opt` whose active set has `size` rows with positive
/// multipliers; the other rows are slack by at least 0.05.
pub fn active_set_instance(rng: &mut ChaCha8Rng, size: usize) -> Instance {
    let m = rng.random_range(size.max(1)..=4);
    let normals = independent(rng, size);
    let u_opt = vec_in(rng, 1.0);
    let mut target = u_opt;
    let mut rows = Vec::new();
    for n in &normals {
        let lambda = rng.random_range(0.05..1.0);
        target -= lambda * n;
        let s = scale(rng);
        rows.push((n * s, n.dot(&u_opt) * s));
    }
    for _ in size..m {
        let n = unit(rng);
        let s = scale(rng);
        rows.push((n * s, (n.dot(&u_opt) - rng.random_range(0.05..1.0)) * s));
    }
    Instance::shuffled(rng, rows, Some(target), Kind::ActiveSet(size))
}

/// Rows with no common point, plus random rows.
pub fn infeasible_instance(rng: &mut ChaCha8Rng) -> Instance {
    let mut rows = Vec::new();
    if rng.random_bool(0.5) {
        // n u >= a and n u <= a - gap.
        let n = unit(rng);
        let a = rng.random_range(-1.0..1.0);
        let gap = rng.random_range(0.01..1.0);
        let (s1, s2) = (scale(rng), scale(rng));
        rows.push((n * s1, a * s1));
        rows.push((-n * s2, -(a - gap) * s2));
    } else {
        // Three coplanar normals with a positive combination equal to zero and positive bounds
        // (sum_k c_k n_k = 0 with c_k > 0, so sum_k c_k h_k > 0 cannot hold).
        let e = independent(rng, 2);
        let (a, b) = (e[0], e[1]);
        let n3 = -(rng.random_range(0.2..2.0) * a + rng.random_range(0.2..2.0) * b);
        for n in [a, b, n3] {
            let s = scale(rng);
            rows.push((n * s, rng.random_range(0.01..1.0) * s));
        }
    }
    while rows.len() < 4 && rng.random_bool(0.5) {
        let s = scale(rng);
        rows.push((unit(rng) * s, rng.random_range(-1.0..1.0) * s));
    }
    Instance::shuffled(rng, rows, None, Kind::Infeasible)
}

/// Four rows through the origin whose normals positively span R^3: the feasible set is {0}.
pub fn only_zero_instance(rng: &mut ChaCha8Rng) -> Instance {
    let e = independent(rng, 3);
    let n4 = -(rng.random_range(0.2..2.0) * e[0]
        + rng.random_range(0.2..2.0) * e[1]
        + rng.random_range(0.2..2.0) * e[2]);
    let rows: Vec<(V, f64)> = e
        .iter()
        .chain(std::iter::once(&n4))
        .map(|n| (n * scale(rng), 0.0))
        .collect();
    Instance::shuffled(rng, rows, None, Kind::OnlyZero)
}

/// Exactly parallel rows (scaled copies, other bounds) or a zero normal, plus random rows.
pub fn degenerate_instance(rng: &mut ChaCha8Rng) -> Instance {
    let n = unit(rng);
    let a = rng.random_range(-1.0..1.0);
    let mut rows = vec![(n, a)];
    match rng.random_range(0..3) {
        // The same row, scaled.
        0 => {
            let s = scale(rng);
            rows.push((n * s, a * s));
        }
        // A parallel row with another bound (either is the tighter one).
        1 => {
            let s = scale(rng);
            rows.push((n * s, (a + rng.random_range(-0.5..0.5)) * s));
        }
        // A zero normal that is always satisfied.
        _ => rows.push((V::zeros(), -rng.random_range(0.0..1.0))),
    }
    while rows.len() < 4 && rng.random_bool(0.6) {
        let s = scale(rng);
        rows.push((unit(rng) * s, rng.random_range(-1.0..1.0) * s));
    }
    Instance::shuffled(rng, rows, None, Kind::Degenerate)
}
