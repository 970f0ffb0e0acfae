//! Summary statistics of a list of non-negative errors.

use serde::Serialize;

/// Count, mean, median, RMSE and maximum of a list of values (in the values' unit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// Number of values.
    pub count: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Median (mean of the two middle values for an even count).
    pub median: f64,
    /// Root mean square.
    pub rmse: f64,
    /// Largest value.
    pub max: f64,
}

impl Summary {
    /// Summarises `values`; `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let mid = sorted.len() / 2;
        let median = if sorted.len() % 2 == 0 {
            0.5 * (sorted[mid - 1] + sorted[mid])
        } else {
            sorted[mid]
        };
        Some(Summary {
            count: values.len(),
            mean: values.iter().sum::<f64>() / n,
            median,
            rmse: (values.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
            max: sorted[sorted.len() - 1],
        })
    }

    /// The same summary with every value multiplied by `factor > 0` (a unit change).
    pub fn scaled(&self, factor: f64) -> Self {
        Summary {
            count: self.count,
            mean: self.mean * factor,
            median: self.median * factor,
            rmse: self.rmse * factor,
            max: self.max * factor,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_known_values() {
        let s = Summary::of(&[3.0, 1.0, 4.0, 2.0]).unwrap();
        assert_eq!(s.count, 4);
        assert_eq!(s.mean, 2.5);
        assert_eq!(s.median, 2.5);
        assert_eq!(s.max, 4.0);
        assert!((s.rmse - (30.0f64 / 4.0).sqrt()).abs() < 1e-12);
        assert_eq!(Summary::of(&[5.0, 1.0, 2.0]).unwrap().median, 2.0);
        assert!(Summary::of(&[]).is_none());
        assert_eq!(s.scaled(2.0).max, 8.0);
    }
}
