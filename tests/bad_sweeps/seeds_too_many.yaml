# expect: seeds | at most 100000
# More seeds per point than a batch may have runs (testbed.batch.sweep.MAX_SEEDS).
seeds: 100001
grid:
  formation.gamma: [1.0, 2.0]
