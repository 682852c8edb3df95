//! foundobj-learner
