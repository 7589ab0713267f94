"""Contact forces (kind ``contact``): the force laws (laws.py: the soft sphere a r^-n of Eq. 26 and the Morse
potential of Eq. 17), the vertex-wall repulsion (wall.py) and the cell-nucleus repulsion (pair.py)."""
