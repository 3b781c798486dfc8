"""The baselines of the paper's Table I, one module per method, each registered by name.

==========================  =========================================  ======================
name                        idea                                       paper reference
==========================  =========================================  ======================
hungarian_insertion         Hungarian seed assignment + cheapest       zhou2021efficient
                            insertion
prioritized_mapf            token passing: vehicles claim tasks in     ma20173
                            priority order, greedily
christofides_clustering     k-medoids clusters, Christofides tour per  kudathanthirige2023optimum
                            cluster cut open at the start
grasp_2opt                  GRASP: RCL construction + randomised       xie2022multiregional
                            2-opt, best of the restarts
genetic_mtsp                GA on a two-part chromosome (order         fan2024multi
                            crossover, inversion, count mutation)
mst_cut_nn                  MST over the tasks cut into K subtrees,    ko2022uav
                            nearest-neighbour order
nearest_insertion           nearest task to the routes, inserted at    chung2024pseudo
                            its cheapest place
round_robin                 random deal of the tasks in round-robin,   ho2020decentralized
                            nearest-neighbour order
==========================  =========================================  ======================

``lpt_balanced`` (the paper's Stage A + B), ``exchange`` and the ``ortools`` reference live
beside this package in :mod:`gcs_planner.planners`.  Every baseline sees only the distance
matrix, honours ``closed`` and ignores ``time_limit`` (none is an anytime method: each runs a
fixed amount of work, so a result depends on the matrix and the seed alone).
"""
