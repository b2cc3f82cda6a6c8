//! Bad values refused before work starts: non-finite safetensors weights, networks too large for
//! the machine, optimiser hyper-parameters out of range; and a property test that arbitrary or
//! mutated safetensors bytes load as a clear error or a valid network, never a panic.
//!
//! The property test runs `PROPTEST_CASES` cases (64 by default); a longer run:
//! `PROPTEST_CASES=10000 cargo test -p nets --test validate --release`.

use nets::{AdamConfig, LayerSpec, NetError, OptimizerConfig, Sequential, SgdConfig};
use proptest::prelude::*;

fn net() -> Sequential {
    Sequential::new(&LayerSpec::mlp(&[3, 4, 2]), 1).unwrap()
}

#[test]
fn nan_weights_are_refused_and_nothing_changes() {
    let mut src = net();
    src.params_mut()[2] = f32::NAN;
    let bytes = src.to_safetensors_bytes().unwrap();
    let mut dst = net();
    let before = dst.params().to_vec();
    let e = dst.load_safetensors_bytes(&bytes, "w.safetensors").unwrap_err();
    assert!(e.to_string().contains("w.safetensors") && e.to_string().contains("non-finite"), "{e}");
    assert_eq!(dst.params(), &before[..]);
}

#[test]
fn a_huge_width_is_refused_with_the_estimate() {
    let e = Sequential::new(&LayerSpec::mlp(&[4, 1 << 40, 2]), 0).unwrap_err();
    assert!(matches!(e, NetError::TooLarge(_)), "{e}");
    assert!(e.to_string().contains("this machine has"), "{e}");
    let e = Sequential::new(&LayerSpec::mlp(&[usize::MAX, usize::MAX, 2]), 0).unwrap_err();
    assert!(matches!(e, NetError::TooLarge(_)), "{e}");
}

#[test]
fn optimiser_bounds() {
    for lr in [f32::NAN, -5.0, 0.0, f32::INFINITY, 100.0] {
        let c = OptimizerConfig::Adam(AdamConfig { lr, ..AdamConfig::default() });
        let e = c.validate().unwrap_err().to_string();
        assert!(e.starts_with("optimizer.lr = "), "{e}");
    }
    let c = OptimizerConfig::Adam(AdamConfig { betas: [0.9, 1.0], ..AdamConfig::default() });
    assert!(c.validate().unwrap_err().to_string().contains("betas[1]"));
    assert!(OptimizerConfig::Adam(AdamConfig::default()).validate().is_ok());
    assert!(OptimizerConfig::Sgd(SgdConfig { momentum: 2.0, ..SgdConfig::default() }).validate().is_err());
}

fn cases() -> ProptestConfig {
    ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64),
    )
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let mut n = net();
        let _ = n.load_safetensors_bytes(&bytes, "fuzz");
    }

    #[test]
    fn mutated_files_error_or_load_finite(flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8), cut in any::<usize>()) {
        let mut bytes = net().to_safetensors_bytes().unwrap();
        for (i, v) in flips {
            let k = i % bytes.len();
            bytes[k] = v;
        }
        if cut.is_multiple_of(4) {
            bytes.truncate(cut % (bytes.len() + 1));
        }
        let mut n = net();
        if n.load_safetensors_bytes(&bytes, "fuzz").is_ok() {
            prop_assert!(n.params().iter().all(|v| v.is_finite()));
        }
    }
}
