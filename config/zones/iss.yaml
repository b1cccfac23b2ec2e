# Astrobee's ISS zones (choreographer and planner default for environment 'iss').
# Source: Astrobee's ground-data-system ISS world (IssWorld/keepins/keepin.json 'KeepinSet', 26 boxes;
# IssWorld/keepouts/keepouts.json 'KeepoutSet', the 4 JEM keep-outs, 2020-09-04), the same numbers as
# astrobee/resources/zones/iss.bin; see reference/astrobee_zones.md. ISS world frame, metres; corners
# written min/max per axis. The keep-in is the UNION of the keep-in boxes (the JEM is jem_main + jem_aft,
# whose bounding box is wider than the union: for y > -9.2365 the union spans only x 9.8595..11.995,
# z 3.7831..5.918). Validated with the robot inflated by 0.30 m (Astrobee's mapper: 0.28 + 0.02).
keepin:
  - {name: keepin_01, min: [-2.3920, -0.6389, 4.1905], max: [-0.9758, 0.6819, 5.4265]}
  - {name: keepin_02, min: [-0.9758, -1.0449, 3.7925], max: [5.8924, 1.0852, 5.9157]}
  - {name: keepin_03, min: [5.8924, -0.6539, 4.1905], max: [6.8085, 0.6669, 5.4265]}
  - {name: keepin_04, min: [10.2722, 1.8510, 4.1895], max: [11.5930, 2.7655, 5.4254]}
  - {name: keepin_05, min: [9.8589, 2.7655, 3.7868], max: [11.9890, 7.3351, 5.9163]}
  - {name: jem_hatch, min: [10.2755, -2.7532, 4.1909], max: [11.5963, -1.8365, 5.5117]}
  - {name: jem_main, min: [9.8595, -9.2365, 3.7831], max: [11.9950, -2.7532, 5.9180]}
  - {name: jem_aft, min: [9.5359, -11.6365, 3.7506], max: [12.3359, -9.2365, 5.9506]}
  - {name: keepin_09, min: [-3.1293, -0.6631, 4.1905], max: [-2.2131, 0.6577, 5.4264]}
  - {name: keepin_10, min: [-3.8182, -1.0684, 3.8746], max: [-3.1293, 1.0652, 5.8082]}
  - {name: keepin_11, min: [-5.1551, -1.5892, 3.5433], max: [-3.8182, 1.5130, 6.1019]}
  - {name: keepin_12, min: [-6.9912, -1.1095, 3.7634], max: [-5.1551, 1.0460, 5.9184]}
  - {name: keepin_13, min: [-7.4074, -0.7071, 4.1569], max: [-6.9912, 0.6609, 5.4331]}
  - {name: keepin_14, min: [-5.1217, -2.1876, 4.2615], max: [-3.8453, -1.5892, 5.4576]}
  - {name: keepin_15, min: [6.7344, -0.6497, 4.1955], max: [7.6506, 0.6711, 5.4315]}
  - {name: keepin_16, min: [7.6506, -1.0584, 3.7911], max: [10.5572, 1.0844, 5.9207]}
  - {name: keepin_17, min: [10.2926, -1.2240, 3.6150], max: [11.6016, 1.2187, 6.0576]}
  - {name: keepin_18, min: [10.2926, 1.2187, 4.1299], max: [11.6016, 2.6927, 5.4979]}
  - {name: keepin_19, min: [10.2926, -2.7575, 4.2238], max: [11.6016, -1.2240, 5.4596]}
  - {name: keepin_20, min: [11.6016, -0.7893, 4.1559], max: [12.0844, 0.8107, 5.5559]}
  - {name: keepin_21, min: [-5.1190, -2.8619, 4.1830], max: [-3.7982, -1.9457, 5.4190]}
  - {name: keepin_22, min: [-5.5223, -6.0225, 3.7660], max: [-3.3922, -2.8619, 5.9082]}
  - {name: keepin_23, min: [-5.7006, -7.2925, 3.6025], max: [-3.2580, -6.0225, 6.0452]}
  - {name: keepin_24, min: [-5.0561, -7.2446, 4.8434], max: [-3.9035, -6.0703, 7.1208]}
  - {name: keepin_25, min: [-5.1023, -7.4795, 6.7986], max: [-3.8149, -6.1919, 7.5009]}
  - {name: keepin_26, min: [-4.8313, -7.2084, 7.3275], max: [-4.0860, -6.4630, 8.0728]}
keepout:
  - {name: jem_aft_stbd, min: [11.8722, -10.5727, 4.4233], max: [12.3539, -9.6330, 5.6942]}
  - {name: jem_aft_deck, min: [10.2721, -11.9284, 3.6015], max: [11.5956, -10.5859, 4.0808]}
  - {name: jem_aft_port, min: [9.5142, -10.5559, 4.5099], max: [9.8240, -9.6458, 5.8497]}
  - {name: jem_mid_port, min: [9.8428, -5.7243, 4.0600], max: [10.1819, -5.3350, 4.6383]}
