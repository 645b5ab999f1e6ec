<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Script code="x = 3"/>
  </BehaviorTree>
</root>
