//! Pole tracking: which pole of one accepted iteration continues which pole of the previous
//! one, so the pole figure can draw the path of every pole over the shaping iterations.
//!
//! Greedy nearest-neighbour matching (closest pair first), which is what the eye does on the
//! paper's Fig. 4; not an optimal assignment, and not needed to be: the paths are drawn, no
//! figure is computed from them.

/// Greedy nearest-neighbour assignment of `prev` to `next`: the closest pair first (ties by
/// index), each pole used at most once. `result[i] = Some(j)` pairs `prev[i]` with `next[j]`;
/// non-finite poles are never paired.
pub(super) fn match_poles(prev: &[[f64; 2]], next: &[[f64; 2]]) -> Vec<Option<usize>> {
    let ok = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    let mut pairs = Vec::with_capacity(prev.len() * next.len());
    for (i, a) in prev.iter().enumerate().filter(|(_, a)| ok(a)) {
        for (j, b) in next.iter().enumerate().filter(|(_, b)| ok(b)) {
            pairs.push(((a[0] - b[0]).hypot(a[1] - b[1]), i, j));
        }
    }
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    let mut result = vec![None; prev.len()];
    let mut used = vec![false; next.len()];
    for (_, i, j) in pairs {
        if result[i].is_none() && !used[j] {
            result[i] = Some(j);
            used[j] = true;
        }
    }
    result
}

/// The path of every pole through the successive `frames` (pole lists): each pole of a frame
/// continues the path whose last point it is matched to by [`match_poles`]; unmatched poles
/// start new paths. Non-finite poles are dropped.
pub(super) fn pole_tracks(frames: &[Vec<[f64; 2]>]) -> Vec<Vec<[f64; 2]>> {
    let ok = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    let mut tracks: Vec<Vec<[f64; 2]>> = Vec::new();
    // (track index, last point) of the tracks alive in the previous frame
    let mut alive: Vec<(usize, [f64; 2])> = Vec::new();
    for frame in frames {
        let next: Vec<[f64; 2]> = frame.iter().copied().filter(ok).collect();
        let prev: Vec<[f64; 2]> = alive.iter().map(|a| a.1).collect();
        let m = match_poles(&prev, &next);
        let mut owner: Vec<Option<usize>> = vec![None; next.len()];
        for (i, j) in m.iter().enumerate() {
            if let Some(j) = j {
                owner[*j] = Some(alive[i].0);
            }
        }
        alive = next
            .iter()
            .zip(owner)
            .map(|(p, t)| {
                let t = t.unwrap_or_else(|| {
                    tracks.push(Vec::new());
                    tracks.len() - 1
                });
                tracks[t].push(*p);
                (t, *p)
            })
            .collect();
    }
    tracks
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poles_are_matched_to_their_nearest_neighbours() {
        let prev = [[-1.0, 1.0], [-1.0, -1.0], [-5.0, 0.0]];
        let next = [[-5.2, 0.0], [-1.1, -0.9], [-1.1, 0.9]];
        assert_eq!(match_poles(&prev, &next), vec![Some(2), Some(1), Some(0)]);
        // different lengths and a NaN: nothing panics, NaN never paired
        let next = [[f64::NAN, 0.0], [-1.0, 1.1]];
        assert_eq!(match_poles(&prev, &next), vec![Some(1), None, None]);
        assert!(match_poles(&[], &next).is_empty());
        let tracks = pole_tracks(&[prev.to_vec(), vec![[-5.2, 0.0], [-1.1, -0.9], [-1.1, 0.9]]]);
        assert_eq!(tracks.len(), 3);
        assert_eq!(tracks[0], vec![[-1.0, 1.0], [-1.1, 0.9]]);
        assert_eq!(tracks[2], vec![[-5.0, 0.0], [-5.2, 0.0]]);
        // a pole appearing later starts its own path
        let tracks = pole_tracks(&[vec![[0.0, 0.0]], vec![[0.0, 0.1], [3.0, 0.0]]]);
        assert_eq!(tracks, vec![vec![[0.0, 0.0], [0.0, 0.1]], vec![[3.0, 0.0]]]);
        // a pole that disappears ends its path; non-finite poles are dropped
        let tracks = pole_tracks(&[
            vec![[0.0, 0.0], [1.0, 0.0]],
            vec![[0.1, 0.0], [f64::INFINITY, 0.0]],
            vec![[0.2, 0.0], [1.0, 0.0]],
        ]);
        assert_eq!(
            tracks,
            vec![
                vec![[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]],
                vec![[1.0, 0.0]],
                vec![[1.0, 0.0]]
            ]
        );
    }
}
