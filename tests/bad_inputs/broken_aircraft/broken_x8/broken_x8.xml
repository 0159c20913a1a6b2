<?xml version="1.0"?>
<fdm_config name="broken_x8" version="2.0">
  <metrics>
    <wingarea unit="FT2"> 8.1 </wingarea>
</fdm_config>
