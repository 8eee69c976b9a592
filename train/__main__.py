"""``python -m train`` lists the training-side commands."""

print(__doc__ or "")
print("""Commands:
  python -m train.build_default --out DIR   build the embedded default bundle (synthetic world)
""")
