//! Small CPU neural networks with hand-written backprop on `faer` (issue #3 fills this in).
