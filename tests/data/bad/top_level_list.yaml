# corpus: a list at the top level
- bounds: [0, 0, 400, 400]
- drones: []
