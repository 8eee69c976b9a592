"""``python -m jaxrisk.train`` lists the training-side commands."""

print(
    """Commands:
  jaxrisk train --recordings R [R ...] --out DIR   train a bundle on your recordings
  jaxrisk build-default --out DIR                  rebuild the embedded default bundle
"""
)
