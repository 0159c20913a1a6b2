# expect: random.params.formation.gamma.choice | refers to a node that contains it
# A choice list that contains itself through an alias.
random:
  samples: 2
  params:
    formation.gamma:
      choice: &a [1.0, 2.0, *a]
