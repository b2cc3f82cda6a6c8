//! Small CPU neural networks with hand-written backprop, GEMM on `faer`, PyTorch-compatible
//! parameter names, initialisation, optimisers and safetensors weights.
//!
//! ```
//! use nets::{LayerSpec, Mode, Optimizer, Sequential, Tensor};
//! let mut net = Sequential::new(&LayerSpec::mlp(&[3, 10, 3]), 7).unwrap();
//! let mut opt = nets::Adam::new(nets::AdamConfig::default());
//! let x = Tensor::new(vec![2, 3], vec![0.1, 0.2, 0.3, -0.1, 0.0, 0.5]).unwrap();
//! let q = net.forward(&x, Mode::Train).unwrap();
//! let (loss, grad) = nets::q_mse(&q, &[0, 2], &[1.0, -1.0]).unwrap();
//! net.zero_grad();
//! net.backward_params(&grad).unwrap();
//! opt.step(&mut net).unwrap();
//! assert!(loss.is_finite());
//! ```

mod conv_s2d;
mod elementwise;
mod error;
pub mod gemm;
mod io;
mod layers;
mod loss;
pub mod mem;
mod net;
mod optim;
mod spec;
mod tensor;

pub use error::NetError;
pub use layers::ParamInfo;
pub use loss::{huber, huber_into, mse, mse_into, q_huber, q_huber_into, q_mse, q_mse_into};
pub use net::{Mode, NamedTensor, NetState, Sequential};
pub use optim::{
    Adam, AdamConfig, AnyOptimizer, Optimizer, OptimizerConfig, RmsProp, RmsPropConfig, Sgd, SgdConfig,
    clip_grad_norm, clip_grad_norm_slice,
};
pub use spec::LayerSpec;
pub use tensor::Tensor;
