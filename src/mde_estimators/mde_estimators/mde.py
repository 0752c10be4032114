"""Model deviation estimators (MDEs) in process: the documented entry for a user's script
(docs/models.md, "In process"). It only names what lives in the package's modules:

- `features.py`: phi(s, a) per skill (`FEATURES`, `features`, `features_batch`);
- `labels.py`: the training labels d(s', M(s, a)) (`label_transitions`);
- `network.py`: the MLP, the asymmetric loss, training (`TrainConfig`, `train_net`);
- `ensemble.py`: several seeds' MDEs answering as one;
- `artifacts.py`: weights.safetensors and metadata.json, written and loaded with their checks;
- `inference.py`: `DeviationEstimator`, which loads artifacts and answers batches;
- `errors.py`: `MdeError`, `ArtifactError`.

    from mde_estimators.mde import DeviationEstimator
    mde = DeviationEstimator.load()                      # the shipped defaults (or a directory)
    d_hat = mde.predict('simulator', states, calls, 'rod_in_box')   # np.ndarray, metres
"""
from .artifacts import default_artifact_dir
from .errors import ArtifactError, MdeError
from .inference import DeviationEstimator

__all__ = ['ArtifactError', 'DeviationEstimator', 'MdeError', 'default_artifact_dir']
