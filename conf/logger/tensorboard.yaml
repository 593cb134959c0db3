name: tb
