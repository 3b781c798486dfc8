# Demo: four survey multirotors (15 m/s cruise, 55 min endurance, 20 % reserve) visit 40 points
# spread over the ridges and valleys of the Jacksboro fault (Cumberland Mountains, Tennessee),
# on the DEM shipped in dem/.  Terrain-following at 40 m above ground; the 950 m AMSL ceiling
# closes the crests of the main ridge (ground above 910 m, highest around 36.50 N 84.24 W), so
# routes that cross it have to go around them through the saddles.
name: jacksboro-demo
dem: ../dem/jacksboro.tif
alpha: 0.5                  # weight of total length vs the longest route (makespan)
safety_height_m: 40         # H_safety above ground
ceiling_amsl_m: 950
max_agl_m: 120
return_home: false
min_separation_m: 30
min_vertical_m: 15

vehicles:                   # start = home (take-off point)
  - {name: uav1, lat: 36.63500, lon: -84.20500, speed_mps: 15, climb_rate_mps: 5, max_flight_time_s: 3300, reserve: 0.2, sysid: 1}
  - {name: uav2, lat: 36.50500, lon: -84.17500, speed_mps: 15, climb_rate_mps: 5, max_flight_time_s: 3300, reserve: 0.2, sysid: 2}
  - {name: uav3, lat: 36.60000, lon: -84.32200, speed_mps: 15, climb_rate_mps: 5, max_flight_time_s: 3300, reserve: 0.2, sysid: 3}
  - {name: uav4, lat: 36.49500, lon: -84.30000, speed_mps: 15, climb_rate_mps: 5, max_flight_time_s: 3300, reserve: 0.2, sysid: 4}

tasks:                      # ground height in the comment
  - {name: t01, lat: 36.64430, lon: -84.23524}   # 555 m
  - {name: t02, lat: 36.64329, lon: -84.28405}   # 795 m, ridge
  - {name: t03, lat: 36.63011, lon: -84.30507}   # 795 m, ridge
  - {name: t04, lat: 36.62907, lon: -84.17587}   # 344 m, valley
  - {name: t05, lat: 36.62540, lon: -84.19457}   # 352 m, valley
  - {name: t06, lat: 36.62529, lon: -84.22203}   # 567 m
  - {name: t07, lat: 36.61729, lon: -84.31654}   # 601 m
  - {name: t08, lat: 36.61653, lon: -84.24786}   # 405 m, valley
  - {name: t09, lat: 36.61286, lon: -84.17087}   # 338 m, valley
  - {name: t10, lat: 36.58916, lon: -84.17032}   # 364 m, valley
  - {name: t11, lat: 36.58753, lon: -84.22419}   # 349 m, valley
  - {name: t12, lat: 36.58494, lon: -84.27162}   # 856 m, ridge
  - {name: t13, lat: 36.58272, lon: -84.19377}   # 320 m, valley
  - {name: t14, lat: 36.57831, lon: -84.29368}   # 739 m, ridge
  - {name: t15, lat: 36.57388, lon: -84.23309}   # 535 m
  - {name: t16, lat: 36.57118, lon: -84.17901}   # 313 m, valley
  - {name: t17, lat: 36.56981, lon: -84.31118}   # 722 m, ridge
  - {name: t18, lat: 36.56969, lon: -84.26601}   # 721 m, ridge
  - {name: t19, lat: 36.56702, lon: -84.20264}   # 388 m, valley
  - {name: t20, lat: 36.56250, lon: -84.28207}   # 726 m, ridge
  - {name: t21, lat: 36.55370, lon: -84.29523}   # 858 m, ridge
  - {name: t22, lat: 36.55008, lon: -84.19096}   # 326 m, valley
  - {name: t23, lat: 36.54881, lon: -84.16655}   # 358 m, valley
  - {name: t24, lat: 36.54832, lon: -84.21626}   # 539 m
  - {name: t25, lat: 36.54769, lon: -84.31123}   # 830 m, ridge
  - {name: t26, lat: 36.54600, lon: -84.23494}   # 876 m, ridge
  - {name: t27, lat: 36.53697, lon: -84.24876}   # 765 m, ridge
  - {name: t28, lat: 36.53657, lon: -84.21330}   # 540 m
  - {name: t29, lat: 36.53316, lon: -84.17813}   # 278 m, valley
  - {name: t30, lat: 36.52950, lon: -84.30370}   # 577 m
  - {name: t31, lat: 36.52337, lon: -84.28461}   # 602 m
  - {name: t32, lat: 36.52333, lon: -84.18935}   # 312 m, valley
  - {name: t33, lat: 36.51483, lon: -84.24104}   # 762 m, ridge
  - {name: t34, lat: 36.51255, lon: -84.31094}   # 579 m
  - {name: t35, lat: 36.50499, lon: -84.25944}   # 752 m, ridge
  - {name: t36, lat: 36.49918, lon: -84.19574}   # 794 m, ridge
  - {name: t37, lat: 36.49391, lon: -84.16886}   # 316 m, valley
  - {name: t38, lat: 36.49183, lon: -84.32171}   # 494 m
  - {name: t39, lat: 36.49082, lon: -84.24370}   # 746 m, ridge
  - {name: t40, lat: 36.49058, lon: -84.27118}   # 772 m, ridge

no_fly:                     # [lat, lon] vertices
  - name: quarry
    polygon: [[36.5950, -84.2050], [36.6100, -84.2050], [36.6100, -84.1850], [36.5950, -84.1850]]
  - name: campground
    polygon: [[36.5950, -84.3050], [36.6050, -84.3080], [36.6110, -84.2950], [36.6050, -84.2840], [36.5960, -84.2880]]
