"""The reference self-calibration trainer, in pieces: one job a module.

``examples/selfcalib_euroc.py`` is the entry point (run it, or ``train(argv)`` from it); this
package holds what it runs, outside the library on purpose (the trainer is an example of using
unicam, not part of it):

- ``cli``: the command line (flags, presets).
- ``data``: sequences (EuRoC folders, plain folders of frames, the synthetic room).
- ``cameras``: the learnable intrinsics of each sequence and their initial guess.
- ``networks``: the depth and the pose network.
- ``loss``: the photometric loss, smoothness and the oracle's true depth and poses.
- ``distributed``: several processes under torchrun (process group, global batch norm, the
  cameras' gradients, the check that all processes agree).
- ``loop``: the training loop, checkpoints and resuming.
- ``report``: scores, the per-epoch history (CSV, plot), report.json and calibration files.
"""
