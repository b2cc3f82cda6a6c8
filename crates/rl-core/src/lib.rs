//! The Gymnasium-style `Env` contract, value-based agents and their training loops (issue #4).
