//! Small statistics for experiment summaries: mean, sample standard deviation, a Student-t 95 %
//! interval over seeds, and the least-squares slope of a line through the origin.

/// Two-sided 97.5 % quantiles of Student's t for 1..=30 degrees of freedom.
const T975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
    2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
];

/// Mean of `xs` (NaN when empty).
pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sample standard deviation (n − 1); 0 for fewer than two values.
pub fn std_dev(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return 0.0;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

/// Half-width of the 95 % confidence interval of the mean (Student t); NaN for fewer than two values,
/// because one seed gives no interval.
pub fn ci95_half_width(xs: &[f64]) -> f64 {
    let n = xs.len();
    if n < 2 {
        return f64::NAN;
    }
    let t = if n - 1 <= 30 { T975[n - 2] } else { 1.96 };
    t * std_dev(xs) / (n as f64).sqrt()
}

/// Least-squares slope of `y = b·x` (a line through the origin): `Σxy / Σx²`.
pub fn slope_through_origin(xs: &[f64], ys: &[f64]) -> f64 {
    let sxy: f64 = xs.iter().zip(ys).map(|(x, y)| x * y).sum();
    let sxx: f64 = xs.iter().map(|x| x * x).sum();
    sxy / sxx
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_match_hand_computation() {
        let xs = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(mean(&xs), 2.5);
        // sample variance = 5/3
        assert!((std_dev(&xs) - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        // t(3) = 3.182, se = sqrt(5/3)/2
        assert!((ci95_half_width(&xs) - 3.182 * (5.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-12);
        assert!(ci95_half_width(&[1.0]).is_nan());
        // y = 0.25 x exactly, and a symmetric perturbation leaves the slope unchanged.
        let x = [1.0, 2.0, 3.0];
        assert!((slope_through_origin(&x, &[0.25, 0.5, 0.75]) - 0.25).abs() < 1e-15);
        // Σxy = 1·1 + 2·1 = 3, Σx² = 5
        assert!((slope_through_origin(&[1.0, 2.0], &[1.0, 1.0]) - 0.6).abs() < 1e-15);
    }
}
