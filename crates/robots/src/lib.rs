//! URDF kinematic trees, forward and inverse kinematics and motion models (issue #5).
