<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Script code="x := 1; x = 2.5"/>
  </BehaviorTree>
</root>
