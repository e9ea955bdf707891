"""streammotp: streaming joint 3D multi-object tracking and trajectory prediction.

Importing the package is cheap on purpose (no torch, MLflow or Hydra), so that plain tools such as
``motp-score`` start fast. Heavy sub-packages are imported where they are used.
"""

__version__ = "0.1.0"
