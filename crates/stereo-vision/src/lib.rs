//! Camera models, rectification, stereo matching and colour segmentation (issue #6).
