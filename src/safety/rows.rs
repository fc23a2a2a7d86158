//! [`KindRows`]: a per-agent table with one row per safety [`Kind`](super::Kind), in one
//! heap block.

/// One row of n values per [`Kind`](super::Kind), the five rows in one block: `rows[kind as usize][i]`.
/// A world keeps several such tables per agent; one block each instead of five keeps the
/// memory a step touches in fewer cache lines.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct KindRows<T> {
    n: usize,
    data: Vec<T>,
}

impl<T: Clone> KindRows<T> {
    /// Five rows of `n` copies of `v`.
    pub fn new(n: usize, v: T) -> Self {
        KindRows { n, data: vec![v; 5 * n] }
    }
    /// Five rows of `n` copies of `v`, keeping the buffer.
    pub fn reset(&mut self, n: usize, v: T) {
        self.n = n;
        self.data.clear();
        self.data.resize(5 * n, v);
    }
    pub fn fill(&mut self, v: T) {
        self.data.iter_mut().for_each(|x| *x = v.clone());
    }
}

impl<T> KindRows<T> {
    /// The row length (agents).
    pub fn n(&self) -> usize {
        self.n
    }
    /// The rows in kind order, kind-major: `as_slice()[kind * n + i]`.
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }
    /// The five rows, mutable at once.
    pub fn rows_mut(&mut self) -> [&mut [T]; 5] {
        let n = self.n;
        let (a, rest) = self.data.split_at_mut(n);
        let (b, rest) = rest.split_at_mut(n);
        let (c, rest) = rest.split_at_mut(n);
        let (d, e) = rest.split_at_mut(n);
        [a, b, c, d, e]
    }
    /// The five rows as vectors, in kind order.
    pub fn into_rows(self) -> [Vec<T>; 5] {
        let n = self.n;
        let mut it = self.data.into_iter();
        std::array::from_fn(|_| it.by_ref().take(n).collect())
    }
}

impl<T> std::ops::Index<usize> for KindRows<T> {
    type Output = [T];
    fn index(&self, k: usize) -> &[T] {
        &self.data[k * self.n..(k + 1) * self.n]
    }
}

impl<T> std::ops::IndexMut<usize> for KindRows<T> {
    fn index_mut(&mut self, k: usize) -> &mut [T] {
        &mut self.data[k * self.n..(k + 1) * self.n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::safety::Kind;

    #[test]
    fn kind_rows_are_five_rows_of_n_in_one_block() {
        let mut r = KindRows::new(3, 0u32);
        r[Kind::Obstacle as usize][1] = 7;
        {
            let [c, k, ..] = r.rows_mut();
            c[2] = 1;
            k[0] = 2;
        }
        assert_eq!(r.as_slice(), &[0, 0, 1, 2, 0, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&r[Kind::Connectivity as usize], &[2, 0, 0]);
        let rows = r.clone().into_rows();
        assert_eq!(rows[2], vec![0, 7, 0]);
        assert!(rows.iter().all(|row| row.len() == 3));
        r.reset(2, 5);
        assert_eq!((r.n(), r.as_slice().len()), (2, 10));
        assert!(r.as_slice().iter().all(|&x| x == 5));
        let empty = KindRows::<f64>::default();
        assert!(empty[Kind::Singularity as usize].is_empty());
    }
}
