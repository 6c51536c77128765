//! One tile's scratch and answers, shared by the tile kernels.
//!
//! Inputs: the cell centres of one tile (row-major, padded to a multiple of [`LANES`] for the
//! grouped kernels). Outputs: the kernels' running bests, which end as the answers ([`Tile`]'s
//! `d` and `slot`), handed to the sums as [`TileAnswers`]. Invariant: `qx`, `qy` have equal
//! lengths; after [`Tile::pad`], a multiple of [`LANES`].

/// Cells the kernel handles at once: one AVX2 vector of f64.
pub(super) const LANES: usize = 4;

/// Tiles of more cells than this go to the blocks of rows ([`super::blocks::nearest_blocks`]; with
/// keys, to [`super::keyed::nearest_loop`]), smaller ones to groups of [`LANES`] cells. For the keyed
/// kernels, measured (cpu-clock samples, one run) at 28 and 36 cells (1024^2 x 10^5, 4096^2 x
/// 10^6) the loop took 8 and 12% fewer than the groups, whose one dependent
/// compare-and-blend chain per group overlaps less; at 4 cells (1024^2 x 10^6) the groups
/// took half the kernel's time.
pub(super) const GROUPED_CELLS: usize = 8;

/// One tile's scratch: cell centres and the kernel's running bests, which end as the
/// answers (`d`, `slot`: row-major over the tile, possibly padded past its cells).
#[derive(Default)]
pub(super) struct Tile {
    pub(super) qx: Vec<f64>,
    pub(super) qy: Vec<f64>,
    pub(super) d: Vec<f64>,
    pub(super) key: Vec<f64>,
    pub(super) slot: Vec<f64>,
    /// The f32 kernel's scratch ([`super::narrow`]).
    pub(super) narrow: super::narrow::Narrow,
}

/// One labelled tile, as [`super::SpatialOrder::label_rows`] hands it over: the cells of columns
/// `i0..i0 + width` and rows `j0..j0 + height`, row-major, each with its squared
/// distance `d` and its nearest agent's sorted index `slot` (an f64, exact below 2^53).
pub struct TileAnswers<'t> {
    pub i0: usize,
    pub j0: usize,
    pub width: usize,
    pub height: usize,
    pub d: &'t [f64],
    pub slot: &'t [f64],
}

impl Tile {
    /// Repeats the last cell centre up to a multiple of [`LANES`] cells (their answers are
    /// computed and dropped), for [`super::keyed::nearest_kernel`].
    pub(super) fn pad(&mut self) {
        let (Some(&x), Some(&y)) = (self.qx.last(), self.qy.last()) else {
            return;
        };
        let padded = self.qx.len().next_multiple_of(LANES);
        self.qx.resize(padded, x);
        self.qy.resize(padded, y);
    }

    /// The centres of the cells of columns `cols` by rows `rows`, row-major.
    pub(super) fn set_cells(&mut self, cols: &[f64], rows: &[f64]) {
        for &y in rows {
            for &x in cols {
                self.qx.push(x);
                self.qy.push(y);
            }
        }
    }

    /// Clears the cell centres and keys, not the answers: every kernel writes the answers of
    /// all the cells it is given, so a tile's need not be zeroed first (a `resize` of the
    /// emptied vectors cost a `memset` call per tile).
    pub(super) fn clear_centres(&mut self) {
        self.qx.clear();
        self.qy.clear();
        self.key.clear();
    }

    /// Makes `d` and `slot` at least `n` long, keeping what they hold.
    #[inline]
    pub(super) fn answers(&mut self, n: usize) {
        if self.d.len() < n {
            self.d.resize(n, 0.0);
            self.slot.resize(n, 0.0);
        }
    }

    pub(super) fn clear(&mut self) {
        self.qx.clear();
        self.qy.clear();
        self.d.clear();
        self.key.clear();
        self.slot.clear();
    }
}
