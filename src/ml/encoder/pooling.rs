//! Sentence pooling as the model's `modules.json` prescribes: mean over the real tokens, then
//! L2 normalisation (sentence-transformers' `Pooling` + `Normalize`).

use burn::tensor::Tensor;

/// Mean of the token states where `mask` is 1, per sentence.
///
/// # Shapes
/// - tokens: `[batch, seq, hidden]`
/// - mask: `[batch, seq]`, 1.0 for real tokens, 0.0 for padding
/// - output: `[batch, hidden]`
pub fn masked_mean(tokens: Tensor<3>, mask: Tensor<2>) -> Tensor<2> {
    let [batch, _, hidden] = tokens.dims();
    let mask = mask.unsqueeze_dim::<3>(2); // [batch, seq, 1]
    let summed = (tokens * mask.clone()).sum_dim(1).reshape([batch, hidden]);
    // The same floor as sentence-transformers, so an all-padding row gives zeros, not NaN.
    let counts = mask.sum_dim(1).reshape([batch, 1]).clamp_min(1e-9);
    summed / counts
}

/// Each row divided by its L2 norm (floored at 1e-12 like `torch.nn.functional.normalize`).
///
/// # Shapes
/// - x: `[batch, hidden]`
/// - output: `[batch, hidden]`
pub fn l2_normalize(x: Tensor<2>) -> Tensor<2> {
    let norm = x.clone().powi_scalar(2).sum_dim(1).sqrt().clamp_min(1e-12); // [batch, 1]
    x / norm
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    #[test]
    fn mean_ignores_masked_tokens() {
        let device = crate::ml::cpu_device();
        let tokens = Tensor::<3>::from_floats(
            [
                [[1.0, 2.0], [3.0, 4.0], [100.0, 100.0]],
                [[2.0, 2.0], [9.0, 9.0], [9.0, 9.0]],
            ],
            &device,
        );
        let mask = Tensor::<2>::from_floats([[1.0, 1.0, 0.0], [1.0, 0.0, 0.0]], &device);
        assert_eq!(rows(masked_mean(tokens, mask)), vec![2.0, 3.0, 2.0, 2.0]);
    }

    #[test]
    fn all_padding_row_is_zero_not_nan() {
        let device = crate::ml::cpu_device();
        let tokens = Tensor::<3>::from_floats([[[1.0, 2.0]]], &device);
        let mask = Tensor::<2>::from_floats([[0.0]], &device);
        assert_eq!(
            rows(l2_normalize(masked_mean(tokens, mask))),
            vec![0.0, 0.0]
        );
    }

    #[test]
    fn normalised_rows_have_unit_length() {
        let device = crate::ml::cpu_device();
        let x = Tensor::<2>::from_floats([[3.0, 4.0], [-1.0, 0.0]], &device);
        let v = rows(l2_normalize(x));
        assert!((v[0] - 0.6).abs() < 1e-6 && (v[1] - 0.8).abs() < 1e-6);
        assert_eq!(&v[2..], &[-1.0, 0.0]);
    }
}
