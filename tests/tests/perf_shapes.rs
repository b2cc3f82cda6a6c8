//! The `perf` figures `nets/train_step/cnn_uav_81x80` and `nets/train_step/cnn_simnav_4x84x84`
//! stand for the studies' own networks: `bench` may not depend on `experiments` (tidy), so its
//! copies of the two layer lists are checked here against the studies' builders.

use bench::perf::work::net_shapes;
use nets::LayerSpec;

fn shape(name: &str) -> (Vec<LayerSpec>, Vec<usize>, usize) {
    let s =
        net_shapes().into_iter().find(|s| s.name == name).unwrap_or_else(|| panic!("no perf shape {name}"));
    (s.layers, s.input, s.batch)
}

#[test]
fn bench_uav_cnn_is_the_study_network() {
    let plan = experiments::uav::Plan::for_size("default").expect("the default uav plan");
    let (layers, input, batch) = shape("cnn_uav_81x80");
    assert_eq!(layers, plan.layers(experiments::uav::Learner::Dqn));
    assert_eq!(input, vec![1, experiments::uav::STATE_H, experiments::uav::STATE_W]);
    assert_eq!(batch, plan.dqn.batch_size);
}

#[test]
fn bench_simnav_cnn_is_the_study_network() {
    let plan = experiments::simnav::Plan::for_size("default").expect("the default simnav plan");
    let (layers, input, batch) = shape("cnn_simnav_4x84x84");
    let image = plan.corridor.image as usize;
    let actions = 2 * plan.corridor_turns_deg.len();
    assert_eq!(layers, plan.cnn.layers(plan.frames, image, actions).expect("the study's layers"));
    assert_eq!(input, vec![plan.frames, image, image]);
    assert_eq!(batch, plan.dqn.batch_size);
}
