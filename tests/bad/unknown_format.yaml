SB_1:
  execute_EB: EB_stop
