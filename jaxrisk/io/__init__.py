"""Files in and out: ``atomic`` (the one atomic writer), ``bundles`` (orbax), ``interop``
(the original authors' torch checkpoints), ``recording`` and ``inputs`` (recordings and
RGB-D batches), ``outputs`` and ``media`` (CSV/JSON/NPZ results, PNG images), ``keys``
(the checkpoint mismatch report)."""
