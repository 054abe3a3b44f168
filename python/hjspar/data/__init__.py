"""Datasets of driving transitions for pretraining (the paper's 300k SafeRandom set).

- ``spar_crop``: SPAR's image preprocessing (192x144 frame -> 42x144 crop).
- ``DatasetWriter`` / ``open_dataset``: NumPy shards with a JSON manifest, appendable,
  resumable and read lazily (``dataset.py`` says why this format).
- ``collect``: SafeRandom rollouts into a dataset (``hjspar-collect``).
"""

from hjspar.data.collect import CollectionReport, collect
from hjspar.data.crop import CROP_SHAPE, spar_crop
from hjspar.data.dataset import RECORD_FIELDS, DatasetWriter, ShardedArray, TransitionDataset, open_dataset

__all__ = [
    "CROP_SHAPE",
    "RECORD_FIELDS",
    "CollectionReport",
    "DatasetWriter",
    "ShardedArray",
    "TransitionDataset",
    "collect",
    "open_dataset",
    "spar_crop",
]
