map: [1, {a: *b}]
