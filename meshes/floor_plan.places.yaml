dock: {x: 0.95, y: 3.95, radius: 0.2}
office_a: {x: 1.2, y: 2.4, radius: 0.2}
office_b: {x: 6.0, y: 0.95, radius: 0.2}
lab: {x: 10.4, y: 1.2, radius: 0.2}
meeting: {x: 4.5, y: 6.7, radius: 0.2}
kitchen: {x: 7.3, y: 6.6, radius: 0.2, yaw: 1.5708}
store: {x: 9.4, y: 6.5, radius: 0.2}
