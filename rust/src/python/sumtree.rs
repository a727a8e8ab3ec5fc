use super::convert::{check_shape, count, floats_f64, ints_i64, parse_seed};
use crate::sumtree::SumTree;
use numpy::PyArray1;
use pyo3::prelude::*;
use rand::SeedableRng;
use rand_pcg::Pcg64;

/// Sum tree over non-negative float64 priorities, for proportional sampling.
#[pyclass(name = "SumTree", module = "skoop._native")]
pub struct PySumTree {
    tree: SumTree,
}

/// Indices: any integer array-like whose values fit in int64 (see convert.rs).
fn read_indices(obj: &Bound<'_, PyAny>) -> PyResult<Vec<i64>> {
    let (idx, shape) = ints_i64(obj, "indices")?;
    check_shape("indices", &shape, &[None])?;
    Ok(idx)
}

#[pymethods]
impl PySumTree {
    #[new]
    fn new(capacity: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Self { tree: SumTree::new(count("capacity", capacity, 1)?)? })
    }

    #[getter]
    fn capacity(&self) -> usize {
        self.tree.capacity()
    }

    fn __len__(&self) -> usize {
        self.tree.capacity()
    }

    /// Sets priorities[j] at indices[j] (integers[k], reals[k]: array-likes that
    /// convert exactly to int64 and float64); last wins on repeats.
    fn update(&mut self, indices: &Bound<'_, PyAny>, priorities: &Bound<'_, PyAny>) -> PyResult<()> {
        let idx = read_indices(indices)?;
        let (p, shape) = floats_f64(priorities, "priorities")?;
        check_shape("priorities", &shape, &[Some(idx.len())])?;
        Ok(self.tree.update(&idx, &p)?)
    }

    /// Priorities at integer indices[k], as float64[k].
    fn get<'py>(&self, py: Python<'py>, indices: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(PyArray1::from_vec(py, self.tree.get_many(&read_indices(indices)?)?))
    }

    fn total(&self) -> f64 {
        self.tree.total()
    }

    fn max(&self) -> f64 {
        self.tree.max()
    }

    /// All leaf priorities, float64[capacity] (a copy).
    fn leaves<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.tree.leaves())
    }

    /// For each u in prefix_sums (reals[k], 0 <= u < total), the leaf i with
    /// cumsum[i-1] <= u < cumsum[i], as int64[k].
    fn find<'py>(&self, py: Python<'py>, prefix_sums: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let (u, shape) = floats_f64(prefix_sums, "prefix_sums")?;
        check_shape("prefix_sums", &shape, &[None])?;
        let found = self.tree.find_many(&u)?;
        Ok(PyArray1::from_vec(py, found.into_iter().map(|i| i as i64).collect()))
    }

    /// Stratified proportional sample: (indices int64[batch], priorities float64[batch]).
    fn sample<'py>(
        &self,
        py: Python<'py>,
        batch_size: &Bound<'py, PyAny>,
        seed: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f64>>)> {
        let mut rng = Pcg64::seed_from_u64(parse_seed(seed)?);
        let (leaves, prios) = self.tree.sample(count("batch_size", batch_size, 1)?, &mut rng)?;
        let leaves = leaves.into_iter().map(|i| i as i64).collect();
        Ok((PyArray1::from_vec(py, leaves), PyArray1::from_vec(py, prios)))
    }

    fn __repr__(&self) -> String {
        format!("SumTree(capacity={}, total={})", self.tree.capacity(), self.tree.total())
    }
}
