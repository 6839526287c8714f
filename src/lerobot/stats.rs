//! Per-dimension statistics of a feature, as LeRobot's `meta/stats.json` stores them: `min`,
//! `max`, `mean`, `std` (population), `count`, and the quantiles `q01` … `q99` that newer
//! LeRobot normalizers use. Every value is a list with one entry per dimension.

use serde_json::{Value, json};

use crate::data::quantile_sorted;

/// The quantiles stored, by key.
const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

/// Statistics of `rows` of `width` values (row-major), or `None` for no rows or width 0.
pub fn feature_stats(values: &[f64], width: usize) -> Option<Value> {
    if width == 0 || values.is_empty() || !values.len().is_multiple_of(width) {
        return None;
    }
    let n = values.len() / width;
    let mut columns: Vec<Vec<f64>> = (0..width)
        .map(|d| values.iter().skip(d).step_by(width).copied().collect())
        .collect();
    let mut out = serde_json::Map::new();
    let mut put = |k: &str, v: Vec<f64>| out.insert(k.to_string(), json!(v));
    let mean: Vec<f64> = columns
        .iter()
        .map(|c| c.iter().sum::<f64>() / n as f64)
        .collect();
    let std: Vec<f64> = columns
        .iter()
        .zip(&mean)
        .map(|(c, m)| (c.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n as f64).sqrt())
        .collect();
    columns.iter_mut().for_each(|c| c.sort_by(f64::total_cmp));
    let q = |c: &[f64], q: f64| quantile_sorted(c, q).unwrap_or(f64::NAN);
    put("min", columns.iter().map(|c| c[0]).collect());
    put("max", columns.iter().map(|c| c[n - 1]).collect());
    put("mean", mean);
    put("std", std);
    for (k, p) in QUANTILES {
        put(k, columns.iter().map(|c| q(c, p)).collect());
    }
    out.insert("count".into(), json!([n]));
    Some(Value::Object(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_are_per_dimension() {
        // Two dims over three rows: (1, 10), (2, 20), (3, 60).
        let s = feature_stats(&[1.0, 10.0, 2.0, 20.0, 3.0, 60.0], 2).expect("stats");
        assert_eq!(s["min"], json!([1.0, 10.0]));
        assert_eq!(s["max"], json!([3.0, 60.0]));
        assert_eq!(s["mean"], json!([2.0, 30.0]));
        assert_eq!(s["q50"], json!([2.0, 20.0]));
        assert_eq!(s["count"], json!([3]));
        let std = s["std"][1].as_f64().expect("number");
        assert!((std - (1400.0f64 / 3.0).sqrt()).abs() < 1e-12, "{std}");
        assert!(feature_stats(&[], 2).is_none());
        assert!(feature_stats(&[1.0, 2.0, 3.0], 2).is_none());
    }
}
