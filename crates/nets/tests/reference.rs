//! Reference test: every `*.json` case in `NETS_REFERENCE_DIR` (default `tests/fixtures`) is replayed
//! and compared at f32 tolerance.
//!
//! The cases were computed with PyTorch in float64 (format in `tests/fixtures/README.md`). Network cases check the output, the
//! loss, every parameter gradient and the input gradient; optimiser cases check the parameters after
//! every step.

use nets::{AnyOptimizer, LayerSpec, Mode, NamedTensor, Optimizer, OptimizerConfig, Sequential, Tensor};
use serde_json::Value;
use std::path::{Path, PathBuf};

const RTOL: f64 = 1e-4;

fn tensor(v: &Value, what: &str) -> Tensor {
    let shape: Vec<usize> =
        serde_json::from_value(v["shape"].clone()).unwrap_or_else(|e| panic!("{what}.shape: {e}"));
    let data: Vec<f64> =
        serde_json::from_value(v["data"].clone()).unwrap_or_else(|e| panic!("{what}.data: {e}"));
    Tensor::new(shape, data.iter().map(|&x| x as f32).collect()).unwrap_or_else(|e| panic!("{what}: {e}"))
}

/// Element-wise `|got − want| <= RTOL·(|want| + max|want|)`: relative, with a floor at the tensor's
/// scale so entries that are almost zero compare at the precision of their neighbours.
fn compare(case: &str, what: &str, got: &Tensor, want: &Tensor) {
    assert_eq!(got.shape, want.shape, "{case}: {what}: shape");
    let scale = want.data.iter().fold(0.0f64, |m, &x| m.max((x as f64).abs()));
    let mut worst = 0.0f64;
    for (i, (&g, &w)) in got.data.iter().zip(&want.data).enumerate() {
        let err = (g as f64 - w as f64).abs();
        let tol = RTOL * ((w as f64).abs() + scale) + 1e-12;
        assert!(err <= tol, "{case}: {what}[{i}] = {g}, reference {w} (|err| {err:.3e} > tol {tol:.3e})");
        worst = worst.max(err / (scale + 1e-30));
    }
    println!("  {case}: {what} {:?} max err / scale {worst:.2e}", want.shape);
}

fn network_case(name: &str, case: &Value) {
    let layers: Vec<LayerSpec> =
        serde_json::from_value(case["layers"].clone()).unwrap_or_else(|e| panic!("{name}: layers: {e}"));
    let mut net = Sequential::new(&layers, 0).unwrap_or_else(|e| panic!("{name}: {e}"));
    let params = case["params"].as_object().unwrap_or_else(|| panic!("{name}: params is not an object"));
    let named: Vec<NamedTensor> =
        params.iter().map(|(k, v)| NamedTensor { name: k.clone(), tensor: tensor(v, k) }).collect();
    net.set_named_params(&named).unwrap_or_else(|e| panic!("{name}: {e}"));

    let x = tensor(&case["input"], "input");
    let y = net.forward(&x, Mode::Train).unwrap_or_else(|e| panic!("{name}: forward: {e}"));
    compare(name, "output", &y, &tensor(&case["output"], "output"));

    let loss = &case["loss"];
    let kind = loss["type"].as_str().unwrap_or_else(|| panic!("{name}: loss.type"));
    let target = tensor(&loss["target"], "loss.target");
    let actions = || -> Vec<usize> {
        serde_json::from_value(loss["actions"].clone())
            .unwrap_or_else(|e| panic!("{name}: loss.actions: {e}"))
    };
    let (l, g) = match kind {
        "mse" => nets::mse(&y, &target),
        "huber" => nets::huber(&y, &target),
        "q_mse" => nets::q_mse(&y, &actions(), &target.data),
        "q_huber" => nets::q_huber(&y, &actions(), &target.data),
        other => panic!("{name}: unknown loss type {other}"),
    }
    .unwrap_or_else(|e| panic!("{name}: loss: {e}"));
    let want_l = loss["value"].as_f64().unwrap_or_else(|| panic!("{name}: loss.value"));
    assert!((l as f64 - want_l).abs() <= RTOL * want_l.abs() + 1e-7, "{name}: loss {l}, reference {want_l}");
    println!("  {name}: loss {l} (reference {want_l})");

    net.zero_grad();
    let gx = net.backward(&g).unwrap_or_else(|e| panic!("{name}: backward: {e}"));
    let grads = case["grads"].as_object().unwrap_or_else(|| panic!("{name}: grads is not an object"));
    assert_eq!(grads.len(), net.param_infos().len(), "{name}: grads must cover every parameter");
    for info in net.param_infos() {
        let want = tensor(
            grads.get(&info.name).unwrap_or_else(|| panic!("{name}: no grad for {}", info.name)),
            &info.name,
        );
        let got = net.grad(&info.name).unwrap_or_else(|| panic!("{name}: {}", info.name));
        compare(name, &format!("grad {}", info.name), &got, &want);
    }
    compare(name, "input_grad", &gx, &tensor(&case["input_grad"], "input_grad"));
}

fn optimizer_case(name: &str, case: &Value) {
    let mut hyper = case["hyper"].clone();
    let kind = case["optimizer"].as_str().unwrap_or_else(|| panic!("{name}: optimizer"));
    hyper["type"] = Value::String(kind.to_string());
    let config: OptimizerConfig =
        serde_json::from_value(hyper).unwrap_or_else(|e| panic!("{name}: hyper: {e}"));
    let mut opt = AnyOptimizer::new(&config);
    let mut p = tensor(&case["initial"], "initial");
    let grads = case["grads"].as_array().unwrap_or_else(|| panic!("{name}: grads"));
    let after = case["after_each_step"].as_array().unwrap_or_else(|| panic!("{name}: after_each_step"));
    assert_eq!(grads.len(), after.len(), "{name}: one 'after' per step");
    assert!(!grads.is_empty(), "{name}: no steps");
    for (s, (g, a)) in grads.iter().zip(after).enumerate() {
        let g = tensor(g, "grad");
        opt.step_slices(&mut p.data, &g.data).unwrap_or_else(|e| panic!("{name}: step {s}: {e}"));
        compare(name, &format!("params after step {}", s + 1), &p, &tensor(a, "after"));
    }
}

#[test]
fn reference_cases() {
    let dir = std::env::var_os("NETS_REFERENCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures"));
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("NETS_REFERENCE_DIR {}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no *.json reference cases in {}", dir.display());
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let case: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let name = case["name"]
            .as_str()
            .map(str::to_string)
            .unwrap_or_else(|| f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default());
        if case.get("optimizer").is_some() {
            optimizer_case(&name, &case);
        } else {
            network_case(&name, &case);
        }
        println!("reference ok: {name}");
    }
}
