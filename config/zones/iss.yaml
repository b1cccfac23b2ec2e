# ISS JEM zones for the choreographer (choreographer parameter zones_file).
# keep-in: the JEM box the planner uses (union bounding box of KeepinSet 6 and 7 of
# astrobee/resources/zones/iss.bin); keep-out: the four JEM keep-out boxes of iss.bin
# (corners as in the file, some flipped). See reference/astrobee_interface.md section 4.2.
keepin:
  - {name: jem, min: [9.536, -11.637, 3.751], max: [12.336, -2.753, 5.951]}
keepout:
  - {name: jem_aft_stbd, min: [12.3539, -10.5727, 4.4233], max: [11.8722, -9.6330, 5.6942]}
  - {name: jem_aft_deck, min: [10.2721, -11.9284, 4.0808], max: [11.5956, -10.5859, 3.6015]}
  - {name: jem_aft_port, min: [9.5142, -10.5559, 5.8497], max: [9.8240, -9.6458, 4.5099]}
  - {name: jem_mid_port, min: [10.1819, -5.3350, 4.6383], max: [9.8428, -5.7243, 4.0600]}
