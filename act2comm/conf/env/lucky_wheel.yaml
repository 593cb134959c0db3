# Lucky Wheel (App. E): 3 regions, rewards [5, -5, 0], the pointer slips with probability p.
name: lucky_wheel
p: 0.2
