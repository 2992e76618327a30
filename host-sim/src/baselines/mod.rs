//! What a control engineer would use instead of the learned controllers, on the same plant,
//! reference, seeds and metrics: the model-based LQT ([`lqt`]; over a learner's own augmented
//! state, [`augmented`]), a tuned PID and the best frozen
//! 3-tap tracker ([`pid`], tuned by [`tuning`]), and the paper's policy-iteration comparison
//! ([`pi_ls`]).
pub mod augmented;
pub mod lqt;
pub mod pi_ls;
pub mod pid;
pub mod tuning;
