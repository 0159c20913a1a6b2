# expect: random.params.formation.gamma.choice | expands to more than
# A billion-laughs alias bomb in a choice list: each level names the one below nine times, so a
# few hundred bytes stand for 9^9 values. Refused while the YAML is read, before any value check.
random:
  samples: 2
  params:
    formation.gamma:
      choice: [&i [&h [&g [&f [&e [&d [&c [&b [&a [1, 2, 3, 4, 5, 6, 7, 8, 9],
        *a, *a, *a, *a, *a, *a, *a, *a], *b, *b, *b, *b, *b, *b, *b, *b],
        *c, *c, *c, *c, *c, *c, *c, *c], *d, *d, *d, *d, *d, *d, *d, *d],
        *e, *e, *e, *e, *e, *e, *e, *e], *f, *f, *f, *f, *f, *f, *f, *f],
        *g, *g, *g, *g, *g, *g, *g, *g], *h, *h, *h, *h, *h, *h, *h, *h], *i, 1.0, 2.0]
