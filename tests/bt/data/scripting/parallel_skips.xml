<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Parallel success_count="-1" failure_count="1"><AlwaysSuccess/><AlwaysFailure _skipIf="true"/></Parallel>
  </BehaviorTree>
</root>
