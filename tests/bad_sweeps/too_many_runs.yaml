# expect: | more than the 100000 a batch may have
# 10 x 10 x 10 x 10 x 10 x 10 = 10^6 points: refused before a single point is expanded.
grid:
  formation.gamma: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
  formation.eta: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
  formation.nu1: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
  formation.nu2: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
  agents.uav1.alpha: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
  formation.beta: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
