# a mission file's sensors, where a calibration belongs
primary: {resolution: [2304, 1296]
