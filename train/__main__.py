"""``python -m train`` lists the training-side commands."""

print(__doc__ or "")
print("""Commands:
  python -m train.run --recordings R [R ...] --out DIR   train a bundle on your recordings
  python -m train.build_default --out DIR               build the embedded default bundle
""")
