"""Generated RGB-D data with exact ground truth: rooms, simulated sensors, domain randomisation.

:func:`generate_scene` renders a procedural room (Open3D ``RaycastingScene``) through a
simulated Kinect (:mod:`~scenecut3d.synthetic.sensors`); :func:`sequence` renders a camera path
through one room with ids that hold across frames; :mod:`~scenecut3d.synthetic.randomized`
turns such rooms into the domain-randomised frames the boundary model is trained on. The
pipeline never imports this subpackage: the demo, the tests, the benchmarks and the training
tools do.
"""

from .randomized import TrainingSample, randomized_scene, texture_images, training_sample
from .scenes import DEFAULT_SYNTHETIC_SEEDS, SyntheticItem, SyntheticScene, default_scene, generate_scene, synthetic_dataset, write_scene
from .sequences import SyntheticSequence, sequence

__all__ = ["SyntheticScene", "generate_scene", "default_scene", "write_scene",
           "SyntheticItem", "synthetic_dataset", "DEFAULT_SYNTHETIC_SEEDS",
           "TrainingSample", "randomized_scene", "training_sample", "texture_images",
           "SyntheticSequence", "sequence"]
