//! The assembler: the pattern once, element colouring, serial and coloured-parallel
//! assembly of a [`Kernel`] into a matrix and vector, local-to-global scatter.
//!
//! With [`Assembler::keep_evaluations`] the elements' basis and geometry at their quadrature
//! points ([`ElementEval`]) are kept between assemblies of an unchanged mesh: a mesh whose
//! control points, weights, quadrature and Hessian need are those of the assembly before
//! (compared by a hash of their bits) is evaluated once more and then read from memory, within
//! a budget of bytes. A mesh that moves between assemblies (an ALE fluid) is evaluated each
//! time, as without the cache; the cached values are the ones a fresh evaluation gives, bit
//! for bit.

use super::*;

/// Raw pointers shared by the threads of one colour; each writes entries no other touches.
#[derive(Clone, Copy)]
pub(super) struct Shared {
    pub(super) matrix: *mut f64,
    pub(super) vector: *mut f64,
}
// SAFETY: used only within one colour, whose element blocks share no degree of freedom, so
// the entries each block writes (rows and columns among its own dofs) are disjoint.
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

/// Serial or parallel assembly.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// One thread, elements in order.
    Serial,
    /// rayon over the element blocks of each colour.
    Parallel,
}

/// Elements, their colouring and the sparsity pattern of a multipatch space with `components`
/// unknowns per control point.
#[derive(Debug)]
pub struct Assembler {
    pub(super) elements: Vec<Element>,
    /// Per patch, its elements' grid: the index of its first element and, per direction, the
    /// upper ends of its spans (ascending), for [`Assembler::element_containing`].
    grids: Vec<(usize, [Vec<f64>; 3])>,
    pub(super) colors: Vec<Vec<std::ops::Range<usize>>>,
    /// Per node, its sorted neighbour nodes (the node-level pattern).
    pub(super) nbr_ptr: Vec<usize>,
    pub(super) nbr: Vec<usize>,
    /// Per element e, at `pos_ptr[e]..pos_ptr[e + 1]`, the value-array position of each block
    /// (row node a, column node b) of its nodes, at `b · n_e + a` ([`Self::position`]): the
    /// scatter's map, found once here instead of by a binary search per block per assembly
    /// (4 bytes per pair of an element's nodes: 2.9 kB for a 27-node element).
    positions: Vec<u32>,
    pos_ptr: Vec<usize>,
    pub(super) pattern: Arc<SymbolicSparseColMat<usize>>,
    pub(super) components: usize,
    pub(super) num_nodes: usize,
    /// The kept evaluations ([`Assembler::keep_evaluations`]).
    pub(super) cache: std::sync::Mutex<EvalCache>,
}

/// Evaluations of every element of one mesh, and the key of the last mesh assembled.
#[derive(Debug, Default)]
pub(super) struct EvalCache {
    /// Largest memory for the evaluations, bytes (0: none kept).
    budget: usize,
    /// The key of the last assembly's mesh.
    seen: Option<u64>,
    /// The key of the kept evaluations and the evaluations, in element order.
    pub(super) kept: Option<(u64, Arc<Vec<ElementEval>>)>,
}

impl Assembler {
    /// The pattern of `mp` with `components` unknowns per control point, and a greedy colouring
    /// of its elements.
    pub fn new(mp: &Multipatch, components: usize) -> Self {
        let elements = elements(mp);
        let nn = mp.num_global();
        // Node → elements.
        let mut el_nodes: Vec<Vec<usize>> = Vec::with_capacity(elements.len());
        let mut count = vec![0usize; nn + 1];
        let mut buf = Vec::new();
        for el in &elements {
            element_nodes(mp, el, &mut buf);
            buf.sort_unstable();
            buf.dedup();
            for &g in &buf {
                count[g + 1] += 1;
            }
            el_nodes.push(buf.clone());
        }
        for i in 0..nn {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut node_els = vec![0usize; count[nn]];
        for (e, nodes) in el_nodes.iter().enumerate() {
            for &g in nodes {
                node_els[fill[g]] = e;
                fill[g] += 1;
            }
        }
        // Node neighbours by marking.
        let mut mark = vec![usize::MAX; nn];
        let mut nbr_ptr = Vec::with_capacity(nn + 1);
        nbr_ptr.push(0);
        let mut nbr = Vec::new();
        let mut row = Vec::new();
        for g in 0..nn {
            row.clear();
            for &e in &node_els[count[g]..count[g + 1]] {
                for &m in &el_nodes[e] {
                    if mark[m] != g {
                        mark[m] = g;
                        row.push(m);
                    }
                }
            }
            row.sort_unstable();
            nbr.extend_from_slice(&row);
            nbr_ptr.push(nbr.len());
        }
        // Dof-level pattern.
        let nc = components;
        let n = nn * nc;
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0);
        let mut row_idx = Vec::with_capacity(nbr.len() * nc * nc);
        for g in 0..nn {
            for _c in 0..nc {
                for &m in &nbr[nbr_ptr[g]..nbr_ptr[g + 1]] {
                    for cm in 0..nc {
                        row_idx.push(m * nc + cm);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        // SAFETY: columns are sorted and unique (sorted unique neighbours, contiguous
        // components), col_ptr is non-decreasing and ends at row_idx.len(), rows < n.
        let pattern = unsafe { SymbolicSparseColMat::new_unchecked(n, n, col_ptr, None, row_idx) };
        assert!(
            u32::try_from(pattern.row_idx().len()).is_ok(),
            "{} matrix entries: more than the scatter's 32-bit positions hold",
            pattern.row_idx().len()
        );
        let mut positions = Vec::new();
        let mut pos_ptr = Vec::with_capacity(elements.len() + 1);
        pos_ptr.push(0);
        for el in &elements {
            element_nodes(mp, el, &mut buf);
            for &gb in &buf {
                for &ga in &buf {
                    let pos = block_position(&nbr_ptr, &nbr, pattern.col_ptr(), nc, ga, gb);
                    positions.push(pos as u32);
                }
            }
            pos_ptr.push(positions.len());
        }
        // Blocks: runs of consecutive elements of one patch and one w-layer spanning up to
        // BLOCK_ROWS rows of v (u fastest inside), kept whole so each thread walks neighbouring
        // elements in serial order (cache reuse). Greedy colouring of the blocks: lowest colour
        // not used by any block sharing a node (a structured patch needs about 3 × 2 colours).
        const BLOCK_ROWS: usize = 8;
        let key = |el: &Element| (el.patch, el.span[2], el.span[1] / BLOCK_ROWS);
        let mut blocks: Vec<std::ops::Range<usize>> = Vec::new();
        for (e, el) in elements.iter().enumerate() {
            match blocks.last_mut() {
                Some(b) if key(&elements[b.end - 1]) == key(el) => b.end = e + 1,
                _ => blocks.push(e..e + 1),
            }
        }
        let mut used: Vec<Vec<u64>> = vec![Vec::new(); nn];
        let mut colors: Vec<Vec<std::ops::Range<usize>>> = Vec::new();
        let mut nodes: Vec<usize> = Vec::new();
        for block in blocks {
            nodes.clear();
            for e in block.clone() {
                nodes.extend_from_slice(&el_nodes[e]);
            }
            nodes.sort_unstable();
            nodes.dedup();
            let mut forbidden: Vec<u64> = Vec::new();
            for &g in &nodes {
                for (w, bits) in used[g].iter().enumerate() {
                    if forbidden.len() <= w {
                        forbidden.resize(w + 1, 0);
                    }
                    forbidden[w] |= bits;
                }
            }
            let mut c = 0;
            while forbidden
                .get(c / 64)
                .is_some_and(|w| w & (1 << (c % 64)) != 0)
            {
                c += 1;
            }
            for &g in &nodes {
                if used[g].len() <= c / 64 {
                    used[g].resize(c / 64 + 1, 0);
                }
                used[g][c / 64] |= 1 << (c % 64);
            }
            if colors.len() <= c {
                colors.resize(c + 1, Vec::new());
            }
            colors[c].push(block);
        }
        let mut grids = Vec::with_capacity(mp.patches().len());
        let mut first = 0;
        for p in mp.patches() {
            let hi: [Vec<f64>; 3] =
                std::array::from_fn(|d| p.knots()[d].elements().map(|(_, _, b)| b).collect());
            let count: usize = hi.iter().map(Vec::len).product();
            grids.push((first, hi));
            first += count;
        }
        debug_assert_eq!(first, elements.len(), "elements are listed patch by patch");
        Self {
            elements,
            grids,
            colors,
            nbr_ptr,
            nbr,
            positions,
            pos_ptr,
            pattern: Arc::new(pattern),
            components,
            num_nodes: nn,
            cache: std::sync::Mutex::new(EvalCache::default()),
        }
    }

    /// Keeps the elements' evaluations between assemblies of an unchanged mesh, within
    /// `bytes` of memory (0: none, the default); see the module docs.
    pub fn keep_evaluations(&self, bytes: usize) {
        let mut c = self
            .cache
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        c.budget = bytes;
        c.kept = None;
    }

    /// The kept evaluations for `mp` and `kernel`: those of the last assembly when it was of
    /// the same mesh, made now when the mesh is the last one's a second time (within the
    /// budget), `None` otherwise.
    fn evaluations(
        &self,
        mp: &Multipatch,
        kernel: &impl Kernel,
    ) -> Result<Option<Arc<Vec<ElementEval>>>, IgaError> {
        use std::hash::{Hash, Hasher};
        let mut c = self
            .cache
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if c.budget == 0 {
            return Ok(None);
        }
        let mut h = std::hash::DefaultHasher::new();
        kernel.hessians().hash(&mut h);
        for p in mp.patches() {
            let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
            kernel.quadrature(deg).hash(&mut h);
            for x in p.points() {
                x.map(f64::to_bits).hash(&mut h);
            }
            for w in p.weights() {
                w.to_bits().hash(&mut h);
            }
        }
        let key = h.finish();
        if let Some((k, evals)) = &c.kept
            && *k == key
        {
            return Ok(Some(evals.clone()));
        }
        c.kept = None;
        if c.seen != Some(key) {
            c.seen = Some(key);
            return Ok(None);
        }
        let fresh = |el: &Element| -> Result<ElementEval, IgaError> {
            let p = &mp.patches()[el.patch];
            let deg = std::array::from_fn(|d| p.knots()[d].degree());
            let mut ev = if kernel.hessians() {
                ElementEval::with_hessians(mp, el.patch, kernel.quadrature(deg))
            } else {
                ElementEval::new(mp, el.patch, kernel.quadrature(deg))
            };
            ev.compute(mp, el)?;
            Ok(ev)
        };
        let Some(first) = self.elements.first() else {
            return Ok(None);
        };
        if fresh(first)?.heap_bytes() * self.elements.len() > c.budget {
            return Ok(None);
        }
        let evals: Vec<ElementEval> = self
            .elements
            .par_iter()
            .map(fresh)
            .collect::<Result<_, _>>()?;
        let evals = Arc::new(evals);
        c.kept = Some((key, evals.clone()));
        Ok(Some(evals))
    }

    /// The elements, in assembly order of [`Mode::Serial`].
    pub fn elements(&self) -> &[Element] {
        &self.elements
    }

    /// An element of `patch` whose closed parameter box holds ξ (None outside the patch's
    /// domain). On a knot any of the elements that meet there serves: [`ElementEval`] evaluates
    /// each in its own span, so all give the same point.
    ///
    /// A binary search per direction (the first span whose upper end reaches ξ), so locating
    /// many points costs O(log n) each.
    pub fn element_containing(&self, patch: usize, xi: [f64; 3]) -> Option<Element> {
        let (first, hi) = self.grids.get(patch)?;
        let mut idx = [0usize; 3];
        for d in 0..3 {
            // Below the first span or NaN: the box check below fails.
            let i = hi[d].partition_point(|&b| b < xi[d]);
            if i == hi[d].len() {
                return None;
            }
            idx[d] = i;
        }
        let k = first + idx[0] + hi[0].len() * (idx[1] + hi[1].len() * idx[2]);
        let e = self.elements[k];
        (0..3)
            .all(|d| xi[d] >= e.lo[d] && xi[d] <= e.hi[d])
            .then_some(e)
    }

    /// Basis and geometry at the one parametric point ξ of `patch` (a degenerate element
    /// [ξ, ξ] puts the single Gauss point there), e.g. for probes and point evaluations.
    ///
    /// # Errors
    /// [`IgaError::Format`] for ξ outside the patch; a degenerate geometry there.
    pub fn point_eval(
        &self,
        mp: &Multipatch,
        patch: usize,
        xi: [f64; 3],
    ) -> Result<ElementEval, IgaError> {
        let mut e = self
            .element_containing(patch, xi)
            .ok_or_else(|| IgaError::Format {
                what: format!("parametric point {xi:?} of patch {patch}"),
                detail: "outside the patch's parameter domain".into(),
            })?;
        e.lo = xi;
        e.hi = xi;
        let mut ev = ElementEval::new(mp, patch, [1; 3]);
        ev.compute(mp, &e)?;
        Ok(ev)
    }

    /// Number of colours of element blocks.
    pub fn num_colors(&self) -> usize {
        self.colors.len()
    }

    /// Number of unknowns.
    pub fn num_dofs(&self) -> usize {
        self.num_nodes * self.components
    }

    /// A zero matrix over the pattern.
    pub fn matrix(&self) -> SparseMatrix {
        SparseMatrix::zeros(self.pattern.clone())
    }

    /// The pattern.
    pub fn pattern(&self) -> &Arc<SymbolicSparseColMat<usize>> {
        &self.pattern
    }

    /// Position in the value array of the block (row node `r`, column node `c`), component 0, 0:
    /// entry (r·n_c + i, c·n_c + j) is at this + (c-column j offset) + i.
    fn position(&self, r: usize, c: usize) -> usize {
        block_position(
            &self.nbr_ptr,
            &self.nbr,
            self.pattern.col_ptr(),
            self.components,
            r,
            c,
        )
    }

    /// Assembles `kernel` over the elements of `mp` (the same numbering as at construction;
    /// the control points may have moved) into `matrix` and/or `vector`, which are overwritten.
    ///
    /// # Errors
    /// [`IgaError::Jacobian`] from an element's geometry.
    ///
    /// # Panics
    /// If the kernel's components, the domain's size or the vector's length differ from the
    /// assembler's.
    pub fn assemble(
        &self,
        mp: &Multipatch,
        kernel: &impl Kernel,
        mut matrix: Option<&mut SparseMatrix>,
        mut vector: Option<&mut [f64]>,
        mode: Mode,
    ) -> Result<(), IgaError> {
        let nc = self.components;
        assert_eq!(
            kernel.components(),
            nc,
            "kernel and assembler components differ"
        );
        assert_eq!(mp.num_global(), self.num_nodes, "another domain");
        if let Some(m) = matrix.as_deref_mut() {
            assert!(
                Arc::ptr_eq(&m.pattern, &self.pattern),
                "matrix of another pattern"
            );
            m.values.iter_mut().for_each(|v| *v = 0.0);
        }
        if let Some(v) = vector.as_deref_mut() {
            assert_eq!(v.len(), self.num_dofs(), "vector length");
            v.iter_mut().for_each(|x| *x = 0.0);
        }
        let shared = Shared {
            matrix: matrix
                .as_mut()
                .map_or(std::ptr::null_mut(), |m| m.values.as_mut_ptr()),
            vector: vector
                .as_mut()
                .map_or(std::ptr::null_mut(), |v| v.as_mut_ptr()),
        };
        let want = (!shared.matrix.is_null(), !shared.vector.is_null());
        let new_local = || Local {
            ev: None,
            ke: Vec::new(),
            fe: Vec::new(),
        };
        let kept = self.evaluations(mp, kernel)?;
        let kept_of = |i: usize| kept.as_ref().map(|k| &k[i]);
        match mode {
            Mode::Serial => {
                let mut local = new_local();
                for i in 0..self.elements.len() {
                    // SAFETY: one thread.
                    unsafe { self.one(mp, kernel, i, kept_of(i), &mut local, shared, want)? };
                }
            }
            Mode::Parallel => {
                for color in &self.colors {
                    color
                        .par_iter()
                        .try_for_each_init(new_local, |local, block| {
                            for i in block.clone() {
                                // SAFETY: blocks of one colour share no dof (see `Shared`).
                                unsafe {
                                    self.one(mp, kernel, i, kept_of(i), local, shared, want)?
                                };
                            }
                            Ok::<(), IgaError>(())
                        })?;
                }
            }
        }
        Ok(())
    }

    /// Adds one element's matrix `ke` (row-major, local dof a·n_c + c over `nodes`) into
    /// `matrix` and its vector `fe` into `vector`: the scatter of [`assemble`](Self::assemble),
    /// for terms a caller integrates itself (face loads, point constraints).
    ///
    /// # Panics
    /// If a pair of `nodes` is outside the pattern (nodes of no common element) or the sizes
    /// differ.
    pub fn add_local(
        &self,
        matrix: Option<&mut SparseMatrix>,
        vector: Option<&mut [f64]>,
        nodes: &[usize],
        ke: &[f64],
        fe: &[f64],
    ) {
        let nc = self.components;
        let n = nodes.len() * nc;
        if let Some(m) = matrix {
            assert!(
                Arc::ptr_eq(&m.pattern, &self.pattern),
                "matrix of another pattern"
            );
            assert_eq!(ke.len(), n * n, "element matrix size");
            let pos: Vec<u32> = nodes
                .iter()
                .flat_map(|&gb| nodes.iter().map(move |&ga| (ga, gb)))
                .map(|(ga, gb)| self.position(ga, gb) as u32)
                .collect();
            // SAFETY: `m` is borrowed exclusively and has this pattern.
            unsafe { self.scatter_matrix(m.values.as_mut_ptr(), nodes, ke, &pos) };
        }
        if let Some(v) = vector {
            assert_eq!(fe.len(), n, "element vector size");
            assert_eq!(v.len(), self.num_dofs(), "vector length");
            // SAFETY: `v` is borrowed exclusively and has one entry per dof.
            unsafe { self.scatter_vector(v.as_mut_ptr(), nodes, fe) };
        }
    }

    /// Adds `ke` (row-major over the dofs of `nodes`) into the value array at `dst`, block
    /// (a, b) at `pos[b · nodes.len() + a]`.
    ///
    /// # Safety
    /// `dst` points to the values of a matrix of this pattern that no other thread writes at
    /// these nodes' entries meanwhile; `pos` holds [`Self::position`] of every pair of `nodes`.
    unsafe fn scatter_matrix(&self, dst: *mut f64, nodes: &[usize], ke: &[f64], pos: &[u32]) {
        let nc = self.components;
        let nl = nodes.len();
        let n = nl * nc;
        assert_eq!(pos.len(), nl * nl, "a position per pair of nodes");
        let cp = self.pattern.col_ptr();
        for (b, &gb) in nodes.iter().enumerate() {
            for a in 0..nl {
                let pos = pos[b * nl + a] as usize;
                for cb in 0..nc {
                    let col_len = cp[gb * nc + cb] - cp[gb * nc];
                    for ca in 0..nc {
                        // SAFETY: within the pattern; exclusive per the caller.
                        unsafe {
                            *dst.add(pos + col_len + ca) += ke[(a * nc + ca) * n + b * nc + cb]
                        };
                    }
                }
            }
        }
    }

    /// Adds `fe` (over the dofs of `nodes`) into the vector at `dst`.
    ///
    /// # Safety
    /// `dst` has one entry per dof, and no other thread writes these nodes' entries meanwhile.
    unsafe fn scatter_vector(&self, dst: *mut f64, nodes: &[usize], fe: &[f64]) {
        let nc = self.components;
        for (a, &ga) in nodes.iter().enumerate() {
            for ca in 0..nc {
                // SAFETY: in range; exclusive per the caller.
                unsafe { *dst.add(ga * nc + ca) += fe[a * nc + ca] };
            }
        }
    }

    /// Evaluates (or takes the kept evaluation `kept`), integrates and scatters element `e`.
    ///
    /// # Safety
    /// No other thread may write the entries of this element's dofs meanwhile.
    #[allow(clippy::too_many_arguments)]
    unsafe fn one(
        &self,
        mp: &Multipatch,
        kernel: &impl Kernel,
        e: usize,
        kept: Option<&ElementEval>,
        local: &mut Local,
        shared: Shared,
        want: (bool, bool),
    ) -> Result<(), IgaError> {
        let el = &self.elements[e];
        let nc = self.components;
        let Local { ev: own, ke, fe } = local;
        let ev: &ElementEval = match kept {
            Some(ev) => ev,
            None => {
                if own.as_ref().is_none_or(|ev| ev.patch != el.patch) {
                    let p = &mp.patches()[el.patch];
                    let deg = std::array::from_fn(|d| p.knots()[d].degree());
                    *own = Some(if kernel.hessians() {
                        ElementEval::with_hessians(mp, el.patch, kernel.quadrature(deg))
                    } else {
                        ElementEval::new(mp, el.patch, kernel.quadrature(deg))
                    });
                }
                let ev = own.as_mut().expect("set above");
                ev.compute(mp, el)?;
                ev
            }
        };
        let n = ev.num_local() * nc;
        ke.resize(n * n, 0.0);
        fe.resize(n, 0.0);
        ke.iter_mut().for_each(|v| *v = 0.0);
        fe.iter_mut().for_each(|v| *v = 0.0);
        kernel.element(
            ev,
            want.0.then_some(&mut ke[..]),
            want.1.then_some(&mut fe[..]),
        );
        let nodes = ev.nodes();
        if want.0 {
            let pos = &self.positions[self.pos_ptr[e]..self.pos_ptr[e + 1]];
            // SAFETY: exclusive per the caller; `pos` is element e's map.
            unsafe { self.scatter_matrix(shared.matrix, nodes, ke, pos) };
        }
        if want.1 {
            // SAFETY: as above.
            unsafe { self.scatter_vector(shared.vector, nodes, fe) };
        }
        Ok(())
    }
}

/// Position in the value array of the block (row node `r`, column node `c`), component 0, 0,
/// of the pattern with node neighbours `nbr` (sorted, at `nbr_ptr`), column pointers
/// `col_ptr` and `nc` components: a binary search in `c`'s neighbours.
fn block_position(
    nbr_ptr: &[usize],
    nbr: &[usize],
    col_ptr: &[usize],
    nc: usize,
    r: usize,
    c: usize,
) -> usize {
    let k = nbr[nbr_ptr[c]..nbr_ptr[c + 1]]
        .binary_search(&r)
        .expect("pattern covers every element pair");
    col_ptr[c * nc] + k * nc
}

pub(super) struct Local {
    pub(super) ev: Option<ElementEval>,
    pub(super) ke: Vec<f64>,
    pub(super) fe: Vec<f64>,
}
