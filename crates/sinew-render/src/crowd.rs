//! Where the instances of a crowd stand: a square grid on the ground.

use sinew_scene::glam::Vec3;

/// `count` positions on the ground plane (y = 0; glTF 2.0 §3.4: +Y up, the model facing +Z),
/// row after row of a square grid `spacing` apart, centred on the origin: where a viewer or
/// a benchmark puts the anchors of a crowd's instances.
///
/// ```
/// use sinew_render::grid_positions;
///
/// let grid = grid_positions(4, 2.0);
/// assert_eq!(grid.len(), 4);
/// assert_eq!(grid[0].x, -1.0);
/// assert_eq!(grid.iter().copied().sum::<sinew_scene::glam::Vec3>(), sinew_scene::glam::Vec3::ZERO);
/// ```
pub fn grid_positions(count: usize, spacing: f32) -> Vec<Vec3> {
    let side = (count as f64).sqrt().ceil().max(1.0) as usize;
    let rows = count.div_ceil(side);
    let offset = |n: usize| 0.5 * (n.saturating_sub(1)) as f32;
    (0..count)
        .map(|i| {
            let (column, row) = (i % side, i / side);
            Vec3::new(
                (column as f32 - offset(side.min(count))) * spacing,
                0.0,
                (row as f32 - offset(rows)) * spacing,
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_is_square_and_spaced() {
        assert!(grid_positions(0, 1.0).is_empty());
        assert_eq!(grid_positions(1, 3.0), [Vec3::ZERO]);
        let hundred = grid_positions(100, 2.0);
        assert_eq!(hundred.len(), 100);
        assert_eq!(hundred[0], Vec3::new(-9.0, 0.0, -9.0));
        assert_eq!(hundred[99], Vec3::new(9.0, 0.0, 9.0));
        // Every pair at least `spacing` apart.
        let five = grid_positions(5, 1.5);
        for (i, a) in five.iter().enumerate() {
            for b in &five[i + 1..] {
                assert!(a.distance(*b) >= 1.5 - 1e-6, "{a} {b}");
            }
        }
    }
}
